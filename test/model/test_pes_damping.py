"""PES joint damping (the model extension ``spine.pes_damping``): closed forms and energy balance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.model.kinematics import Drive, ReelMotion
from fish_twin.model.params import FishParams, params_from_mapping, params_to_mapping
from fish_twin.model.steady_state import periodic_steady_state, simulate_from_rest
from fish_twin.model.tail import TailConstants, TailState, fin_drive, max_fin_step, rk4_step

from ..conftest import drag_free
from .test_dynamics import _cumulative_simpson

C_S = 2e-3   # N m s


def test_free_vibration_decays_at_the_closed_form_rate(params: FishParams) -> None:
    """Drive still: θ̈ + (c/I) θ̇ + (κ2/I) θ = 0, so ζ = c / (2 √(κ2 I)) and ω_d = ω_n √(1 − ζ²)."""
    p = drag_free(params).replace(**{"spine.pes_damping": C_S})
    tc = TailConstants.from_params(p)
    k2 = 0.3
    wn = math.sqrt(k2 / tc.fin_inertia_o2)
    zeta = C_S / (2.0 * math.sqrt(k2 * tc.fin_inertia_o2))
    assert 0.02 < zeta < 0.5                                  # a real, underdamped test
    still = fin_drive(Drive(ReelMotion(0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0, 0.0,
                            p.spine.aes_length, 0.0, 0.0, 0.0))
    wd = wn * math.sqrt(1.0 - zeta**2)
    h = 2 * math.pi / wd / 4000
    state, q = TailState(1e-3, 0.0), [1e-3]
    for _ in range(4 * 4000):                                 # four periods
        state = rk4_step(tc, k2, state, h, still, still, still)
        q.append(float(state.q2))
    q_arr = np.array(q)
    peaks = [i for i in range(1, q_arr.size - 1) if q_arr[i - 1] < q_arr[i] >= q_arr[i + 1]]
    assert len(peaks) >= 3
    ratio = q_arr[peaks[1]] / q_arr[peaks[0]]
    assert ratio == pytest.approx(math.exp(-zeta * wn * 2 * math.pi / wd), rel=1e-4)
    assert (peaks[2] - peaks[1]) * h == pytest.approx(2 * math.pi / wd, rel=1e-3)


def test_energy_balance_counts_the_damper(params: FishParams) -> None:
    """E_k + E_p changes by the work of τJ1 plus the (negative) damper work, at every step."""
    p = drag_free(params).replace(**{"spine.pes_damping": C_S})
    traj = simulate_from_rest(p, 4.0, 1.31, 0.3, steps_per_cycle=4096)
    ld = traj.loads
    energy = (ld.kinetic_energy + ld.potential_energy)[0]
    h = float(traj.time[0, 1] - traj.time[0, 0])
    n = (energy.size - 1) // 2 * 2 + 1
    work = _cumulative_simpson((ld.joint_torque * ld.theta1_rate)[0][:n], h)
    dissipated = _cumulative_simpson(ld.drag_power[0][:n], h)
    assert dissipated[-1] < -1e-4                            # the damper takes energy
    change = energy[:n:2] - energy[0]
    assert np.max(np.abs(change - work - dissipated)) / np.max(np.abs(change)) < 1e-6
    # The damper's power is −c θ̇s² exactly (no drag here).
    np.testing.assert_allclose(ld.drag_power, -C_S * ld.theta_s_rate**2, rtol=1e-12, atol=1e-15)


def test_damping_flattens_the_soft_fin_resonance_and_costs_power(params: FishParams) -> None:
    f = np.linspace(0.5, 7.5, 15)
    peaks, power = [], []
    for c in (0.0, 1e-3, 4e-3):
        traj = periodic_steady_state(params.replace(**{"spine.pes_damping": c}), f, np.full(f.size, 0.164))
        amp = 0.5 * (traj.loads.theta_s.max(axis=-1) - traj.loads.theta_s.min(axis=-1))
        peaks.append(float(amp.max()))
        power.append(float(traj.motor_power(0.0).mean()))
    assert peaks[0] > peaks[1] > peaks[2]
    assert power[0] < power[1] < power[2]


def test_the_step_limit_respects_a_strong_damper(params: FishParams) -> None:
    tc = TailConstants.from_params(params.replace(**{"spine.pes_damping": 1.0}))
    assert max_fin_step(tc, 0.164) == pytest.approx(0.25 * tc.fin_inertia_o2 / 1.0)


def test_files_without_the_key_load_as_undamped(params: FishParams) -> None:
    data = params_to_mapping(params)
    del data["spine"]["pes_damping"]
    assert params_from_mapping(data).spine.pes_damping == 0.0
    with pytest.raises(Exception, match="must be >= 0"):
        params.replace(**{"spine.pes_damping": -1e-3})
