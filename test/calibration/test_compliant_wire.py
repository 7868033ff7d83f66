"""The compliant-wire prototype screened in docs/calibration.md (``bench/compliant_wire.py``).

Its figures stand on two checks: a stiff wire gives the package's rigid-wire model back, and a
compliant one keeps the energy balance of the steady cycle (the motor supplies what drag and
the Lighthill force take, through the wire).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state

from ..conftest import ROOT

sys.path.insert(0, str(ROOT / "bench"))

from compliant_wire import Batch, CompliantTail

CONDITIONS = Batch(np.array([4.0, 6.0]), np.array([1.31, 10.51]), np.array([0.15, 5.0]))
"""(f [Hz], κ2 [N m], κ1 [N m]): the paper's 4 Hz set and its 6 Hz optimum."""


@pytest.mark.timeout(240)
def test_a_stiff_wire_is_the_rigid_model(params: FishParams) -> None:
    """K_w = 1e4 N m/rad (≈ 700 κ1_max): mean and variance of P_m within 1 % of M12's."""
    cyc = CompliantTail(params, 1e4).steady(CONDITIONS)
    rigid = periodic_steady_state(params, CONDITIONS.frequency_hz, CONDITIONS.pes_stiffness)
    p = rigid.motor_power(CONDITIONS.aes_stiffness)
    np.testing.assert_allclose(cyc.power.mean(axis=-1), p.mean(axis=-1), rtol=0.01)
    np.testing.assert_allclose(cyc.power.var(axis=-1), p.var(axis=-1), rtol=0.01)
    np.testing.assert_allclose(np.abs(cyc.beta).max(axis=-1), np.abs(rigid.drive.beta).max(axis=-1), rtol=0.01)


def test_a_compliant_wire_balances_energy_and_changes_the_motion(params: FishParams) -> None:
    """K_w = 30: the mean of P_m and of the wire's power, 2 c_J × what drag and the Lighthill force take.

    2 c_J: β = 2 q1 and M8's joint-torque factor, the rigid model's count (test_dynamics).
    """
    tail = CompliantTail(params, 30.0)
    cyc = tail.steady(CONDITIONS)
    dissipated = -(cyc.drag_power + cyc.reactive_power).mean(axis=-1)
    assert np.all(dissipated > 0.0)
    np.testing.assert_allclose(cyc.wire_power.mean(axis=-1), 2.0 * tail.cj * dissipated, rtol=1e-5)
    np.testing.assert_allclose(cyc.power.mean(axis=-1), 2.0 * tail.cj * dissipated, rtol=1e-5)
    assert np.max(cyc.residual) < 1e-7
    # β lags and differs from the command by more than the stiff wire's error.
    beta_c = tail.command(cyc.phase, CONDITIONS.omega[:, None])[0]
    assert np.all(np.max(np.abs(cyc.beta - beta_c), axis=-1) > 0.05 * np.max(np.abs(beta_c), axis=-1))
