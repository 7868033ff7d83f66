"""Analysis: maps agree with single-condition tuning; η_r; highest safe frequency (M20)."""

from __future__ import annotations

import numpy as np
import pytest

from fish_twin.model.analysis import (
    aes_max_frequency,
    cycle_metrics,
    max_safe_frequency,
    stiffness_map,
    tune,
)
from fish_twin.model.cycles import cycle_peak
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import pes_stiffness


@pytest.fixture(scope="module")
def small_map(params: FishParams):
    return stiffness_map(params, [2.0, 4.0, 6.0], [0.3e-3, 0.5e-3, 0.8e-3])


@pytest.mark.parametrize(("i", "j"), [(0, 0), (1, 1), (2, 2), (2, 0)])
def test_map_matches_single_tune(params: FishParams, small_map, i: int, j: int) -> None:
    f = small_map.frequency_hz[i]
    k2 = small_map.pes_stiffness[j]
    single = tune(params, f, k2)
    # The batch uses the step of its stiffest condition, the single run its own: RK4 differences.
    assert small_map.aes_stiffness_optimal[i, j] == pytest.approx(single.aes_stiffness_optimal, rel=1e-4)
    assert small_map.variance_rigid[i, j] == pytest.approx(single.variance_rigid, rel=1e-4)
    assert small_map.eta_r[i, j] == pytest.approx(single.eta_r, rel=1e-4)
    assert small_map.aes_stiffness_min[i, j] == pytest.approx(single.aes_stiffness_min, rel=1e-4)


def test_eta_r_is_squared_correlation_when_unclipped(params: FishParams) -> None:
    traj = periodic_steady_state(params, 6.0, 10.51)
    result = tune(params, 6.0, 10.51, traj=traj)
    assert not result.clipped
    a, b = traj.power_split()
    assert result.eta_r == pytest.approx(np.corrcoef(a[0], b[0])[0, 1] ** 2, rel=1e-9)
    assert result.eta_a == pytest.approx(result.variance_rigid - result.variance_optimal, rel=1e-12)


def test_rows_per_batch_gives_the_same_map(params: FishParams, small_map) -> None:
    seen: list[tuple[int, int]] = []
    chunked = stiffness_map(params, [2.0, 4.0, 6.0], [0.3e-3, 0.5e-3, 0.8e-3], rows_per_batch=1,
                            progress=lambda d, t: seen.append((d, t)))
    assert seen == [(1, 3), (2, 3), (3, 3)]
    np.testing.assert_allclose(chunked.aes_stiffness_optimal, small_map.aes_stiffness_optimal, rtol=1e-5)


def test_cycle_metrics_consistency(params: FishParams) -> None:
    traj = periodic_steady_state(params, 4.0, 1.31)
    m = cycle_metrics(traj, 0.15).row()
    beta_amp = params.transmission.reel_ratio * np.arcsin(params.transmission.eccentric_ratio)
    assert m["aes_energy_max"] == pytest.approx(0.5 * 0.15 * beta_amp**2, rel=1e-4)
    assert m["amp_theta1"] == pytest.approx(beta_amp / 2, rel=1e-4)
    assert m["torque_mean"] * 2 * np.pi * 4.0 == pytest.approx(m["power_mean"], rel=1e-9)


def test_printed_model_thrust_of_model_md(md8_params: FishParams) -> None:
    # MODEL.md §9: the printed model's mean thrust at 4 Hz, κ2 = 1.31 is about −0.19 N.
    m = cycle_metrics(periodic_steady_state(md8_params, 4.0, 1.31), 0.15).row()
    assert m["thrust_mean"] == pytest.approx(-0.19, abs=0.005)


def test_max_safe_frequency(params: FishParams) -> None:
    k2 = float(pes_stiffness(params, 0.8e-3))
    result = max_safe_frequency(params, k2)
    assert result.aes_reached and result.rigid_reached
    assert result.aes_frequency_hz > result.rigid_frequency_hz
    limit = params.motor.power_allowable
    # At each frequency found, the peak power sits at the limit.
    for f, k1 in ((result.aes_frequency_hz, result.aes_stiffness_at_max), (result.rigid_frequency_hz, 0.0)):
        peak = cycle_peak(periodic_steady_state(params, f, k2).motor_power(k1))
        assert peak == pytest.approx(limit, rel=1e-5)
    assert result.peak_power_saved > 0.0
    # The AES's f_max alone (tune's intervals) is the same search, without the rigid one.
    assert aes_max_frequency(params, k2) == pytest.approx(result.aes_frequency_hz, rel=1e-12)


def test_printed_model_numbers_are_unchanged(md8_params: FishParams) -> None:
    """`morison` stays what it was: MODEL.md §8 at 6 Hz, 0.8 mm PES, as first published by this twin
    (κ1* 3.2736 N m, rigid variance 454.26 W², 391.01 W² with the 0.4 mm AES, mean P_m 14.291 W)."""
    k2 = float(pes_stiffness(md8_params, 0.8e-3))
    result = tune(md8_params, 6.0, k2)
    assert result.aes_stiffness_optimal == pytest.approx(3.2736, abs=5e-5)
    assert result.variance_rigid == pytest.approx(454.26, abs=5e-3)
    assert result.power_mean == pytest.approx(14.291, abs=5e-4)
    traj = periodic_steady_state(md8_params, 6.0, k2)
    assert float(traj.motor_power(md8_params.aes_stiffness).var()) == pytest.approx(391.01, abs=5e-3)
