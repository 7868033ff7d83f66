"""Tail dynamics (M4–M8): energy balance, steady-state symmetry and residual, linear limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.model.kinematics import Drive, ReelMotion, drive_from_motor
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state, settle_from_rest, simulate_from_rest
from fish_twin.model.tail import TailConstants, TailState, fin_drive, rk4_step

from ..conftest import drag_free


def _cumulative_simpson(y: np.ndarray, h: float) -> np.ndarray:
    """∫ y dt at every even sample (composite Simpson over sample pairs)."""
    pairs = (y[:-2:2] + 4.0 * y[1:-1:2] + y[2::2]) * (h / 3.0)
    return np.concatenate([[0.0], np.cumsum(pairs)])


@pytest.mark.parametrize("chord", ["constant", "arc"])
@pytest.mark.parametrize("hydro", ["morison", "morison_reactive"])
def test_energy_balance_without_drag(params: FishParams, chord: str, hydro: str) -> None:
    """E_k + E_p changes only by the work of τJ1 along q1, at every step."""
    p = drag_free(params.replace(**{"model.chord_length": chord, "model.hydrodynamics": hydro}))
    traj = simulate_from_rest(p, 4.0, 1.31, 0.3, steps_per_cycle=4096)
    ld = traj.loads
    energy = (ld.kinetic_energy + ld.potential_energy)[0]
    power = (ld.joint_torque * ld.theta1_rate)[0]
    h = float(traj.time[0, 1] - traj.time[0, 0])
    n = (energy.size - 1) // 2 * 2 + 1
    work = _cumulative_simpson(power[:n], h)
    change = energy[:n:2] - energy[0]
    scale = np.max(np.abs(change))
    assert scale > 1e-3                      # the test is not vacuous
    assert np.max(np.abs(change - work)) / scale < 1e-6


def test_drag_free_steady_cycle_does_no_work(params: FishParams) -> None:
    traj = periodic_steady_state(drag_free(params), 4.0, 1.31, steps_per_cycle=2048)
    power = (traj.loads.joint_torque * traj.loads.theta1_rate)[0]
    assert abs(power.mean()) < 1e-9 * np.abs(power).mean()


@pytest.mark.parametrize("hydro", ["morison", "morison_reactive"])
def test_drag_dissipates_and_motor_mean_power_balances_it(params: FishParams, hydro: str) -> None:
    p = params.replace(**{"model.hydrodynamics": hydro})
    traj = periodic_steady_state(p, [2.0, 4.0, 6.0], [0.164, 1.31, 10.51])
    drag = traj.loads.drag_power.mean(axis=-1)
    assert np.all(drag < 0.0)
    # τJ1 q̇1 supplies what drag (and, reactive, the Lighthill force) takes; checked via P_m:
    tail_power = (traj.loads.joint_torque * traj.loads.theta1_rate).mean(axis=-1)
    energy_consistent = traj.motor_power(0.0, convention=_ec()).mean(axis=-1)
    paper = traj.motor_power(0.0).mean(axis=-1)
    np.testing.assert_allclose(energy_consistent, tail_power, rtol=1e-9)
    np.testing.assert_allclose(paper, 2.0 * tail_power, rtol=1e-9)   # the paper counts it twice
    if hydro == "morison":
        np.testing.assert_allclose(tail_power, -drag, rtol=1e-5)


def _ec():
    from fish_twin.model.params import ModelConvention
    return ModelConvention.ENERGY_CONSISTENT


def _step_by_step(params: FishParams, f: float, k2: float, q0: float, v0: float, steps: int,
                  n: int) -> np.ndarray:
    """Integrate with the scalar per-step API, as the dynamics node does."""
    tc = TailConstants.from_params(params)
    omega = 2.0 * math.pi * f
    h = 2.0 * math.pi / steps / omega
    state = TailState(q0, v0)
    out = [state]
    for k in range(n):
        t = k * h
        d = [fin_drive(drive_from_motor(omega * (t + c * h), omega, params)) for c in (0.0, 0.5, 1.0)]
        state = rk4_step(tc, k2, state, h, *d)
        out.append(state)
    return np.array(out, dtype=float)


@pytest.mark.parametrize(("f", "k2"), [(4.0, 1.31), (6.0, 10.51), (1.0, 0.164)])
def test_steady_state_is_periodic_and_odd(params: FishParams, f: float, k2: float) -> None:
    traj = periodic_steady_state(params, f, k2)
    assert traj.residual[0] < 1e-8
    n = traj.steps_per_cycle
    q0, v0 = float(traj.state.q2[0, 0]), float(traj.state.q2_rate[0, 0])
    path = _step_by_step(params, f, k2, q0, v0, n, n)
    omega = 2 * math.pi * f
    # Odd symmetry over half a period, periodicity over a whole one (the per-step path, not the batch).
    assert abs(path[n // 2, 0] + q0) < 1e-8 and abs(path[n // 2, 1] + v0) / omega < 1e-8
    assert abs(path[n, 0] - q0) < 1e-8 and abs(path[n, 1] - v0) / omega < 1e-8
    # The batch's mirrored second half is what the per-step integrator produces.
    np.testing.assert_allclose(path[:n, 0], traj.state.q2[0], atol=1e-8)


def test_from_rest_settles_on_the_steady_cycle(params: FishParams) -> None:
    f, k2 = 6.0, 10.51
    steady = periodic_steady_state(params, f, k2)
    n = steady.steps_per_cycle
    cycles = 40
    rest = simulate_from_rest(params, f, k2, cycles / f, steps_per_cycle=n)
    last = rest.state.q2[0, (cycles - 1) * n:cycles * n]
    assert np.max(np.abs(last - steady.state.q2[0])) < 1e-6
    first = rest.state.q2[0, :n]
    assert np.max(np.abs(first - steady.state.q2[0])) > 1e-3   # there was a transient


def test_step_size_convergence(params: FishParams) -> None:
    coarse = periodic_steady_state(params, 6.0, 10.51, steps_per_cycle=256)
    fine = periodic_steady_state(params, 6.0, 10.51, steps_per_cycle=2048)
    a_c, b_c = coarse.power_split()
    a_f, b_f = fine.power_split()
    k_c = -np.mean((a_c - a_c.mean()) * (b_c - b_c.mean())) / b_c.var()
    k_f = -np.mean((a_f - a_f.mean()) * (b_f - b_f.mean())) / b_f.var()
    assert k_c == pytest.approx(k_f, rel=1e-6)
    assert a_c.var() == pytest.approx(a_f.var(), rel=1e-5)


def test_small_amplitude_forced_response_is_linear(params: FishParams) -> None:
    """Drag-free, tiny drive: M7 is M22 q̈2 + κ2 q2 = κ2 q1 − (M22 + D) q̈1, D = M2 l1 l_c2."""
    eps = 1e-4
    p = drag_free(params.replace(**{"transmission.eccentric_ratio": eps}))
    tc = TailConstants.from_params(p)
    k2 = 1.31
    wn = math.sqrt(k2 / tc.fin_inertia_o2)
    d = tc.fin_mass * p.spine.aes_length * tc.fin_com
    freqs = np.array([0.3, 0.6, 0.9, 1.2]) * wn / (2 * math.pi)
    traj = periodic_steady_state(p, freqs, k2, steps_per_cycle=2048)
    w = 2 * math.pi * freqs
    ratio = (wn**2 + (1.0 + d / tc.fin_inertia_o2) * w**2) / (wn**2 - w**2)
    amp_q1 = p.transmission.reel_ratio * eps / 2.0
    amp_q2 = 2.0 * np.mean(traj.state.q2 * np.sin(traj.phase), axis=-1)   # signed: phase flips at ω_n
    np.testing.assert_allclose(amp_q2 / amp_q1, ratio, rtol=1e-4)


def test_free_vibration_at_the_fin_natural_frequency(params: FishParams) -> None:
    """Drive held still: the fin rings at ω_n = sqrt(κ2/(I2 + M2 l_c2²)) about O2."""
    p = drag_free(params)
    tc = TailConstants.from_params(p)
    k2 = 2.57
    wn = math.sqrt(k2 / tc.fin_inertia_o2)
    still = fin_drive(Drive(ReelMotion(0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0, 0.0,
                            p.spine.aes_length, 0.0, 0.0, 0.0))
    h = 2 * math.pi / wn / 2000
    state = TailState(1e-5, 0.0)
    q = [state.q2]
    for _ in range(20_000):                  # ten periods
        state = rk4_step(tc, k2, state, h, still, still, still)
        q.append(state.q2)
    q_arr = np.array(q)
    crossings = np.nonzero((q_arr[:-1] > 0) & (q_arr[1:] <= 0))[0]
    frac = q_arr[crossings] / (q_arr[crossings] - q_arr[crossings + 1])
    times = (crossings + frac) * h
    period = np.mean(np.diff(times))
    assert 2 * math.pi / period == pytest.approx(wn, rel=1e-6)


def test_settling_from_rest_agrees_with_shooting(params: FishParams) -> None:
    shot = periodic_steady_state(params, [3.0, 6.0], [1.31, 10.51])
    settled = settle_from_rest(params, [3.0, 6.0], [1.31, 10.51], steps_per_cycle=shot.steps_per_cycle)
    assert settled.iterations > 5
    np.testing.assert_allclose(settled.state.q2, shot.state.q2, atol=1e-7)
