"""Transmission (M9–M12) and the split P_m = A + κ1·B (MODEL.md §5)."""

from __future__ import annotations

import numpy as np
import pytest

from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.steady_state import periodic_steady_state


@pytest.fixture(scope="module")
def traj(params: FishParams):
    return periodic_steady_state(params, [3.0, 6.0], [2.57, 10.51])


@pytest.mark.parametrize("convention", list(ModelConvention))
def test_power_is_a_plus_kappa_b(traj, convention: ModelConvention) -> None:
    a, b = traj.power_split(convention)
    for k1 in (0.0, 0.35, 4.2):
        np.testing.assert_allclose(traj.motor_power(k1, convention), a + k1 * b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("convention", list(ModelConvention))
def test_kappa1_never_changes_mean_power(traj, convention: ModelConvention) -> None:
    base = traj.motor_power(0.0, convention).mean(axis=-1)
    for k1 in (0.15, 1.0, 9.57):
        np.testing.assert_allclose(traj.motor_power(k1, convention).mean(axis=-1), base, rtol=1e-9)
    _, b = traj.power_split(convention)
    assert np.all(np.abs(b.mean(axis=-1)) < 1e-9 * np.abs(b).mean(axis=-1))


def test_b_is_the_rate_of_half_beta_squared(traj, params: FishParams) -> None:
    _, b = traj.power_split()
    beta = np.asarray(traj.drive.beta)
    np.testing.assert_allclose(b, beta * np.asarray(traj.drive.beta_rate), rtol=1e-12)
    # The AES energy ½κ1β² swings by κ1 ∫B dt; its cycle mean of d/dt is zero.
    e = traj.aes_energy(2.0)
    assert e.max() == pytest.approx(0.5 * 2.0 * (params.transmission.reel_ratio
                                                 * np.arcsin(params.transmission.eccentric_ratio)) ** 2,
                                    rel=1e-4)


def test_torque_times_speed_is_power(traj) -> None:
    for convention in ModelConvention:
        torque = traj.motor_torque(1.3, convention)
        np.testing.assert_allclose(torque * traj.omega[:, None], traj.motor_power(1.3, convention),
                                   rtol=1e-12, atol=1e-12)


def test_conventions_differ_as_specified(traj, params: FishParams) -> None:
    """energy_consistent halves the tail term and flips the reel-inertia term (c_J, s_J)."""
    a_p, _ = traj.power_split(ModelConvention.PAPER)
    a_e, _ = traj.power_split(ModelConvention.ENERGY_CONSISTENT)
    g = params.transmission.reel_ratio
    tail = g * traj.loads.joint_torque * traj.drive.reel.rate
    reel = params.transmission.drive_inertia * traj.drive.reel.acceleration * traj.drive.reel.rate
    np.testing.assert_allclose(a_p, tail - reel, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a_e, 0.5 * tail + reel, rtol=1e-12, atol=1e-12)
