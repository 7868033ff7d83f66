"""Vectorised integration of the tail: periodic steady state by shooting, and from-rest runs.

The motor turns at constant ω, so the drive is a function of the motor phase φm = ωt alone:
with N steps per cycle the RK4 stages sit at the same phases for every frequency, and rates
simply scale with ω (MODEL.md §2). Many conditions (f, κ2) therefore integrate together as one
numpy batch through the same right-hand side the per-step API uses (:func:`tail.rk4_step`).

The steady state is odd-symmetric over half a period, x(t + T/2) = −x(t) (MODEL.md §3), so it
is found by Newton shooting on x(T/2; x0) + x0 = 0 over *half* a period, with a
finite-difference Jacobian integrated in the same batch. The full cycle is the half cycle and
its mirror image.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast, overload

import numpy as np

from fish_twin.model import tail_kernel
from fish_twin.model.errors import SteadyStateError
from fish_twin.model.kinematics import Drive, ReelMotion, drive_from_reel, reel_from_motor_angle
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.tail import (
    FinDrive,
    TailConstants,
    TailLoads,
    TailState,
    fin_drive,
    max_fin_step,
    rk4_step,
    tail_loads,
)
from fish_twin.model.transmission import aes_energy, motor_power, motor_torque, power_split

__all__ = ["MIN_STEPS_PER_CYCLE", "Trajectory", "default_steps_per_cycle", "periodic_steady_state",
           "settle_from_rest", "simulate_from_rest", "steps_per_cycle_each"]

MIN_STEPS_PER_CYCLE = 256
"""Fewest RK4 steps per motor cycle: enough to resolve P_m's harmonics for the statistics."""

STEADY_TOLERANCE = 1e-11
"""Shooting stops when |q2(T/2) + q2(0)| and |q̇2(T/2) + q̇2(0)|/ω are below this [rad]."""

ACCEPT_TOLERANCE = 1e-8
_COARSE_MIN_STEPS = 128
"""A steady state whose half-period residual stays above this [rad] is an error."""


@dataclass(frozen=True)
class Trajectory:
    """A batch of tail trajectories on a uniform time grid. Arrays are (B, K): B conditions, K samples.

    ``steady`` trajectories hold exactly one whole cycle (K = N samples, the endpoint excluded),
    so a plain mean over the last axis is the cycle average.
    """

    params: FishParams
    frequency_hz: np.ndarray      # (B,) [Hz]
    pes_stiffness: np.ndarray     # (B,) κ2 [N m]
    steps_per_cycle: int          # N
    time: np.ndarray              # (B, K) [s]
    phase: np.ndarray             # (K,) motor angle φm [rad]
    state: TailState              # q2 [rad], q̇2 [rad/s], (B, K)
    drive: Drive                  # (B, K)
    loads: TailLoads              # (B, K)
    steady: bool
    residual: np.ndarray          # (B,) half-period shooting residual [rad] (0 for from-rest runs)
    iterations: int

    @property
    def omega(self) -> np.ndarray:
        """ω = 2πf [rad/s], (B,)."""
        return np.asarray(2.0 * math.pi * self.frequency_hz)

    @property
    def convention(self) -> ModelConvention:
        """The transmission convention of the parameter set (MODEL.md §4)."""
        return self.params.model.model_convention

    def power_split(self, convention: ModelConvention | None = None) -> tuple[np.ndarray, np.ndarray]:
        """A(t), B(t) with P_m = A + κ1·B (MODEL.md §5), (B, K) [W], [rad²/s]."""
        split = power_split(self.loads.joint_torque, self.drive, self.params, convention)
        return np.asarray(split.a), np.asarray(split.b)

    def motor_power(self, aes_stiffness: Any, convention: ModelConvention | None = None) -> np.ndarray:
        """P_m [W] (M12) for AES stiffness κ1 [N m] (scalar or (B,))."""
        k = np.asarray(aes_stiffness, dtype=float)
        return np.asarray(motor_power(self.loads.joint_torque, self.drive,
                                      k[..., None] if k.ndim else k, self.params, convention))

    def motor_torque(self, aes_stiffness: Any, convention: ModelConvention | None = None) -> np.ndarray:
        """T_m [N m] (M11) for AES stiffness κ1 [N m] (scalar or (B,))."""
        k = np.asarray(aes_stiffness, dtype=float)
        return np.asarray(motor_torque(self.loads.joint_torque, self.drive,
                                       k[..., None] if k.ndim else k, self.params, convention))

    def aes_energy(self, aes_stiffness: Any) -> np.ndarray:
        """E_aes = ½ κ1 β² [J] (M9)."""
        k = np.asarray(aes_stiffness, dtype=float)
        return np.asarray(aes_energy(k[..., None] if k.ndim else k, self.drive.beta))


def _as_batch(frequency_hz: Any, pes_stiffness: Any) -> tuple[np.ndarray, np.ndarray]:
    f, k2 = np.broadcast_arrays(np.atleast_1d(np.asarray(frequency_hz, dtype=float)),
                                np.atleast_1d(np.asarray(pes_stiffness, dtype=float)))
    if f.ndim != 1:
        raise ValueError("frequency_hz and pes_stiffness must broadcast to one dimension")
    if not np.all(np.isfinite(f)) or np.any(f <= 0.0):
        raise ValueError(f"frequency_hz must be finite and > 0, got {f}")
    if not np.all(np.isfinite(k2)) or np.any(k2 <= 0.0):
        raise ValueError(f"pes_stiffness must be finite and > 0, got {k2}")
    return f.astype(float).copy(), k2.astype(float).copy()


def steps_per_cycle_each(params: FishParams, frequency_hz: Any, pes_stiffness: Any) -> np.ndarray:
    """Each condition's own N (even, ≥ 256) keeping ω_n h ≤ FIN_STEP_LIMIT, as an int array (B,)."""
    f, k2 = _as_batch(frequency_hz, pes_stiffness)
    tc = TailConstants.from_params(params)
    n = np.maximum(MIN_STEPS_PER_CYCLE, np.ceil(1.0 / (f * max_fin_step(tc, k2))).astype(int))   # T / h_max
    return np.asarray(n + (n % 2), dtype=int)


def default_steps_per_cycle(params: FishParams, frequency_hz: Any, pes_stiffness: Any) -> int:
    """Steps per cycle N (even) that keep ω_n h ≤ FIN_STEP_LIMIT and N ≥ 256 for every condition."""
    return int(np.max(steps_per_cycle_each(params, frequency_hz, pes_stiffness)))


class _Stages(Sequence[FinDrive]):
    """The drive terms of M7 at each stage phase, made on demand from the (2N, B) arrays."""

    def __init__(self, fd: FinDrive) -> None:
        self._fd = fd
        self._n = next(np.shape(x)[0] for x in fd if np.ndim(x))

    def __len__(self) -> int:
        return int(self._n)

    @overload
    def __getitem__(self, j: int) -> FinDrive: ...
    @overload
    def __getitem__(self, j: slice) -> Sequence[FinDrive]: ...
    def __getitem__(self, j: int | slice) -> FinDrive | Sequence[FinDrive]:
        if isinstance(j, slice):
            return [self[i] for i in range(*j.indices(len(self)))]
        return FinDrive(*(cast(np.ndarray, x)[j] if np.ndim(x) else x for x in self._fd))


def _stage_drives(params: FishParams, omega: np.ndarray, steps: int) -> tuple[Drive, Sequence[FinDrive]]:
    """The drive at every RK4 stage phase of one cycle (2N phases), as (2N, B) arrays and per stage."""
    phases = np.arange(2 * steps) * (math.pi / steps)
    angle, d1, d2 = (np.asarray(x)[:, None]
                     for x in reel_from_motor_angle(phases, params.transmission.eccentric_ratio))
    w = omega[None, :]
    reel = ReelMotion(angle, d1 * w, d2 * w * w, d1)
    full = drive_from_reel(reel, params)
    fd = fin_drive(full)
    return full, _Stages(FinDrive(*(np.asarray(x) if np.ndim(x) else x for x in fd)))


def _index_drive(drive: Drive, j: Any) -> Drive:
    def pick(x: Any) -> Any:
        return x[j] if np.ndim(x) else x
    reel = ReelMotion(*(pick(x) for x in drive.reel))
    return Drive(reel, *(pick(x) for x in drive[1:]))


def _transpose_drive(drive: Drive, batch: int) -> Drive:
    """(K, B)-shaped drive fields → (B, K), broadcasting fields that do not depend on ω."""
    def t(x: Any) -> Any:
        arr = np.asarray(x)
        return np.ascontiguousarray(np.broadcast_to(arr, (arr.shape[0], batch)).T) if arr.ndim else arr
    reel = ReelMotion(*(t(x) for x in drive.reel))
    return Drive(reel, *(t(x) for x in drive[1:]))


def _unit_stages(params: FishParams, steps: int) -> np.ndarray:
    """The drive terms of M7 at the 2N stage phases of a cycle for ω = 1 rad/s, (7, 2N) (the kernel's input)."""
    phases = np.arange(2 * steps) * (math.pi / steps)
    angle, d1, d2 = (np.asarray(x) for x in reel_from_motor_angle(phases, params.transmission.eccentric_ratio))
    fd = fin_drive(drive_from_reel(ReelMotion(angle, d1, d2, d1), params))
    return np.ascontiguousarray([np.broadcast_to(np.asarray(x, dtype=float), phases.shape) for x in fd])


def _integrate(tc: TailConstants, kappa2: np.ndarray, q: np.ndarray, v: np.ndarray, h: np.ndarray,
               stages: Sequence[FinDrive], n_steps: int, record: bool = False, *,
               unit: np.ndarray | None = None, omega: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """RK4 over ``n_steps`` steps from (q, v) [rad, rad/s], (B,) or (R, B) for R states per condition.

    With ``unit`` (:func:`_unit_stages`) and ``omega`` [rad/s] the compiled kernel runs
    (:mod:`fish_twin.model.tail_kernel`), else the numpy path through :func:`tail.rk4_step`.
    """
    if unit is not None and omega is not None and tail_kernel.AVAILABLE:
        shape = np.shape(q)
        batch = shape[-1]
        column = np.tile(np.arange(batch), int(np.prod(shape[:-1], dtype=int)))
        q_end, v_end, out_q, out_v = tail_kernel.integrate(
            np.ravel(q), np.ravel(v), column, np.ascontiguousarray(h, dtype=float), np.ascontiguousarray(
                kappa2, dtype=float), np.ascontiguousarray(omega, dtype=float), unit, n_steps,
            np.asarray(tc.strip_points), np.asarray(tc.strip_weights), tc.fin_normal_drag,
            tc.fin_mass * tc.fin_com, tc.fin_inertia_o2, record, tc.pes_damping)
        rows = [out_q[k].reshape(shape) for k in range(n_steps)] if record else []
        rows_v = [out_v[k].reshape(shape) for k in range(n_steps)] if record else []
        return q_end.reshape(shape), v_end.reshape(shape), rows, rows_v
    qs: list[np.ndarray] = []
    vs: list[np.ndarray] = []
    m = len(stages)
    for k in range(n_steps):
        if record:
            qs.append(q)
            vs.append(v)
        j = (2 * k) % m
        nxt = rk4_step(tc, kappa2, TailState(q, v), h, stages[j], stages[(j + 1) % m], stages[(j + 2) % m])
        q, v = cast(np.ndarray, nxt.q2), cast(np.ndarray, nxt.q2_rate)
    return q, v, qs, vs


def _trajectory(params: FishParams, tc: TailConstants, f: np.ndarray, k2: np.ndarray, steps: int,
                full_drive: Drive, q: np.ndarray, v: np.ndarray, sample_index: np.ndarray,
                steady: bool, residual: np.ndarray, iterations: int) -> Trajectory:
    omega = 2.0 * math.pi * f
    drive_kb = _index_drive(full_drive, (2 * sample_index) % (2 * steps))
    drive = _transpose_drive(drive_kb, f.size)
    phase = sample_index * (2.0 * math.pi / steps)
    loads = tail_loads(tc, k2[:, None], drive, q, v)
    return Trajectory(params=params, frequency_hz=f, pes_stiffness=k2, steps_per_cycle=steps,
                      time=phase[None, :] / omega[:, None], phase=phase, state=TailState(q, v),
                      drive=drive, loads=loads, steady=steady, residual=residual,
                      iterations=iterations)


Jacobian = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""∂R/∂x0 of the half-period residual per condition: (J00, J01, J10, J11), each (B,)."""


def _fd_jacobian(tc: TailConstants, k2: np.ndarray, omega: np.ndarray, h: np.ndarray, stages: Sequence[FinDrive],
                 steps: int, q0: np.ndarray, v0: np.ndarray, unit: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray, Jacobian]:
    """The residual at x0 and its finite-difference Jacobian, three trajectories in one batch."""
    dq, dv = 1e-6, 1e-6 * omega
    qe, ve, _, _ = _integrate(tc, k2, np.stack([q0, q0 + dq, q0]), np.stack([v0, v0, v0 + dv]),
                              h, stages, steps // 2, unit=unit, omega=omega)
    jac = ((qe[1] - qe[0]) / dq + 1.0, (qe[2] - qe[0]) / dv, (ve[1] - ve[0]) / dq, (ve[2] - ve[0]) / dv + 1.0)
    return qe[0] + q0, ve[0] + v0, jac


def _broyden(jac: Jacobian, s_q: np.ndarray, s_v: np.ndarray, y_q: np.ndarray, y_v: np.ndarray,
             omega: np.ndarray) -> Jacobian:
    """Broyden's rank-one update J + (y − J s) sᵀW / (sᵀW s), W = diag(1, 1/ω²) (q̇ scaled by 1/ω)."""
    j00, j01, j10, j11 = jac
    wq, wv = s_q, s_v / (omega * omega)
    denom = s_q * wq + s_v * wv
    safe = denom > 1e-300
    denom = np.where(safe, denom, 1.0)
    e_q = np.where(safe, y_q - (j00 * s_q + j01 * s_v), 0.0) / denom
    e_v = np.where(safe, y_v - (j10 * s_q + j11 * s_v), 0.0) / denom
    return j00 + e_q * wq, j01 + e_q * wv, j10 + e_v * wq, j11 + e_v * wv


def _shoot(tc: TailConstants, k2: np.ndarray, omega: np.ndarray, steps: int, stages: Sequence[FinDrive],
           q0: np.ndarray, v0: np.ndarray, tolerance: float, max_iterations: int, *,
           jacobian: Jacobian | None = None, record: bool = False, unit: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, Jacobian, list[np.ndarray], list[np.ndarray]]:
    """Newton–Broyden on R(x0) = x(T/2; x0) + x0 = 0 over half a period.

    The first Jacobian is a finite difference from the same batch (three trajectories), unless
    one is given (e.g. from a coarser grid); after it every iteration integrates the nominal
    trajectory alone and updates the Jacobian by Broyden's formula (superlinear convergence).
    Stops when the residual at x0 is below ``tolerance``; with ``record`` the half cycle from
    that x0 is returned. Returns (q0, v0, residual, iterations, Jacobian, qs, vs).
    """
    h = (2.0 * math.pi / steps) / omega
    residual = np.full_like(q0, np.inf)
    jac = jacobian
    last: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None   # (r_q, r_v, step_q, step_v)
    qs: list[np.ndarray] = []
    vs: list[np.ndarray] = []
    for iteration in range(1, max_iterations + 1):
        if jac is None:
            r_q, r_v, jac = _fd_jacobian(tc, k2, omega, h, stages, steps, q0, v0, unit)
            qs, vs = [], []
        else:
            q_end, v_end, qs, vs = _integrate(tc, k2, q0, v0, h, stages, steps // 2, record=record, unit=unit,
                                              omega=omega)
            r_q, r_v = q_end + q0, v_end + v0
            if last is not None:
                jac = _broyden(jac, last[2], last[3], r_q - last[0], r_v - last[1], omega)
        residual = np.maximum(np.abs(r_q), np.abs(r_v) / omega)
        if not np.all(np.isfinite(residual)):
            break
        if np.all(residual < tolerance) and (qs or not record):
            return q0, v0, residual, iteration, jac, qs, vs
        j00, j01, j10, j11 = jac
        det = j00 * j11 - j01 * j10
        step_q = (j11 * r_q - j01 * r_v) / det
        step_v = (j00 * r_v - j10 * r_q) / det
        # Converged conditions stay put (a zero step), so Broyden leaves their Jacobian alone.
        done = residual < tolerance
        step_q, step_v = np.where(done, 0.0, step_q), np.where(done, 0.0, step_v)
        q0, v0 = q0 - step_q, v0 - step_v
        last = (r_q, r_v, -step_q, -step_v)
    return q0, v0, residual, max_iterations, jac if jac is not None else _nan_jacobian(q0), qs, vs


def _nan_jacobian(like: np.ndarray) -> Jacobian:
    nan = np.full_like(like, np.nan)
    return nan, nan, nan, nan


def periodic_steady_state(params: FishParams, frequency_hz: Any, pes_stiffness: Any, *,
                          steps_per_cycle: int | None = None, tolerance: float = STEADY_TOLERANCE,
                          max_iterations: int = 30,
                          initial_state: tuple[Any, Any] | None = None) -> Trajectory:
    """The periodic steady state for each (f, κ2) condition, one whole cycle from φm = 0.

    Parameters
    ----------
    params : fish parameters (hydrodynamics, chord and convention options included)
    frequency_hz : tail-beat frequency f [Hz], scalar or (B,)
    pes_stiffness : κ2 [N m], scalar or (B,), broadcast against ``frequency_hz``
    steps_per_cycle : RK4 steps per cycle N (even); default :func:`default_steps_per_cycle`
    tolerance : Newton stops below this half-period residual [rad]
    initial_state : a guess (q2(0) [rad], q̇2(0) [rad/s]) per condition, e.g. the steady state of
        nearby parameters; it replaces the coarse-grid start

    Raises
    ------
    SteadyStateError
        If any condition's residual stays above 1e-8 rad.
    """
    f, k2 = _as_batch(frequency_hz, pes_stiffness)
    steps = steps_per_cycle or default_steps_per_cycle(params, f, k2)
    if steps % 2 or steps < 8:
        raise ValueError(f"steps_per_cycle must be even and >= 8, got {steps}")
    tc = TailConstants.from_params(params)
    omega = 2.0 * math.pi * f
    h = (2.0 * math.pi / steps) / omega
    full_drive, stages = _stage_drives(params, omega, steps)
    half = steps // 2

    q0, v0 = np.zeros_like(f), np.zeros_like(f)
    iterations = 0
    jacobian: Jacobian | None = None
    if initial_state is not None:
        q0 = np.broadcast_to(np.asarray(initial_state[0], dtype=float), f.shape).copy()
        v0 = np.broadcast_to(np.asarray(initial_state[1], dtype=float), f.shape).copy()
    elif steps >= 4 * _COARSE_MIN_STEPS:
        # A cheap start: shoot on a 4× coarser grid (still stable, ω_n h ≤ 1); its Jacobian
        # starts the fine grid's Broyden iterations, which then integrate one trajectory each.
        coarse = (steps // 8) * 2
        _, coarse_stages = _stage_drives(params, omega, coarse)
        q0, v0, _, iterations, jacobian, _, _ = _shoot(tc, k2, omega, coarse, coarse_stages, q0, v0, 1e-6,
                                                       max_iterations, unit=_unit_stages(params, coarse))
    # The fine grid: the recorded half cycle is that of the accepted x0 (no separate check pass).
    unit = _unit_stages(params, steps)
    q0, v0, residual, n, _, qs, vs = _shoot(tc, k2, omega, steps, stages, q0, v0, tolerance, max_iterations,
                                            jacobian=jacobian, record=True, unit=unit)
    iterations += n
    if not qs:        # not converged: the half cycle from the last x0, for the error report
        _, _, qs, vs = _integrate(tc, k2, q0, v0, h, stages, half, record=True, unit=unit, omega=omega)
    if not np.all(np.isfinite(residual)) or np.any(residual > ACCEPT_TOLERANCE):
        worst = int(np.nanargmax(np.where(np.isfinite(residual), residual, np.inf)))
        raise SteadyStateError(
            f"no periodic steady state at f = {f[worst]:g} Hz, κ2 = {k2[worst]:g} N m: "
            f"half-period residual {residual[worst]:.3g} rad after {iterations} Newton iterations "
            f"(N = {steps} steps per cycle; a larger N may help)")
    q_half, v_half = np.stack(qs, axis=1), np.stack(vs, axis=1)
    q = np.concatenate([q_half, -q_half], axis=1)
    v = np.concatenate([v_half, -v_half], axis=1)
    return _trajectory(params, tc, f, k2, steps, full_drive, q, v, np.arange(steps),
                       True, residual, iterations)


def simulate_from_rest(params: FishParams, frequency_hz: Any, pes_stiffness: Any, duration_s: float, *,
                       steps_per_cycle: int | None = None) -> Trajectory:
    """Tail motion from rest (q2 = q̇2 = 0 at t = 0, φm = 0) over ``duration_s`` seconds.

    Samples are every h = T/N, from t = 0 to the last step at or before ``duration_s``.
    """
    if not duration_s > 0.0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    f, k2 = _as_batch(frequency_hz, pes_stiffness)
    if np.unique(f).size != 1:
        raise ValueError("simulate_from_rest needs one frequency per batch (a common time grid)")
    steps = steps_per_cycle or default_steps_per_cycle(params, f, k2)
    tc = TailConstants.from_params(params)
    omega = 2.0 * math.pi * f
    h = (2.0 * math.pi / steps) / omega
    full_drive, stages = _stage_drives(params, omega, steps)
    n = math.floor(duration_s / float(h[0]) + 1e-9)
    q_end, v_end, qs, vs = _integrate(tc, k2, np.zeros_like(f), np.zeros_like(f), h, stages, n, record=True,
                                      unit=_unit_stages(params, steps), omega=omega)
    q = np.stack([*qs, q_end], axis=1)
    v = np.stack([*vs, v_end], axis=1)
    return _trajectory(params, tc, f, k2, steps, full_drive, q, v, np.arange(n + 1),
                       False, np.zeros_like(f), 0)


def settle_from_rest(params: FishParams, frequency_hz: Any, pes_stiffness: Any, *,
                     steps_per_cycle: int | None = None, tolerance: float = 1e-8,
                     max_cycles: int = 2000) -> Trajectory:
    """The steady state the slow way: integrate from rest, cycle by cycle, until it settles.

    Settled means the state at the start of a cycle changes by less than ``tolerance`` [rad]
    (q̇2 scaled by 1/ω).

    Returns the last cycle as a steady trajectory; ``iterations`` counts the cycles integrated.
    Raises :class:`SteadyStateError` if it has not settled after ``max_cycles``.
    """
    f, k2 = _as_batch(frequency_hz, pes_stiffness)
    steps = steps_per_cycle or default_steps_per_cycle(params, f, k2)
    tc = TailConstants.from_params(params)
    omega = 2.0 * math.pi * f
    h = (2.0 * math.pi / steps) / omega
    full_drive, stages = _stage_drives(params, omega, steps)
    unit = _unit_stages(params, steps)
    q, v = np.zeros_like(f), np.zeros_like(f)
    change = np.full_like(f, np.inf)
    for cycle in range(1, max_cycles + 1):  # noqa: B007 - reported below
        q_new, v_new, _, _ = _integrate(tc, k2, q, v, h, stages, steps, unit=unit, omega=omega)
        change = np.maximum(np.abs(q_new - q), np.abs(v_new - v) / omega)
        q, v = q_new, v_new
        if np.all(change < tolerance):
            break
    else:
        raise SteadyStateError(f"not settled after {max_cycles} cycles (change {np.max(change):.3g} rad)")
    q_end, v_end, qs, vs = _integrate(tc, k2, q, v, h, stages, steps, record=True, unit=unit, omega=omega)
    residual = np.maximum(np.abs(q_end - q), np.abs(v_end - v) / omega)
    return _trajectory(params, tc, f, k2, steps, full_drive, np.stack(qs, axis=1), np.stack(vs, axis=1),
                       np.arange(steps), True, residual, cycle + 1)
