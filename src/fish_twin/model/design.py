"""κ1–κ2 co-design for a mission, and the κ1*(f) schedule of a variable-stiffness AES (MODEL.md §5–§7).

A mission is a set of tail-beat frequencies f_i with time weights w_i (normalised to sum 1).
For one PES κ2, the steady state at each f_i gives P_m = A_i + κ1·B_i and T_m = T0_i + κ1·T1_i
(κ1 never changes the motion, MODEL.md §5), so over the mission

- the weighted variance Σ w_i var(P_i) is still a convex quadratic in κ1 (M13): its minimiser is
  exact, −Σ w_i cov(A_i, B_i) / Σ w_i var(B_i) (M14);
- the mean power Σ w_i mean(A_i) and the mean thrust do not depend on κ1 at all;
- peak power and peak |torque| are convex, piecewise linear in κ1 (as M15).

The design searches the stock grid of both spines: every PES thickness is one batch of steady
states over the mission's frequencies, and every AES thickness of the stock is evaluated
exactly on it. A pair is feasible when κ1 lies within every frequency's bounds (M17, M18), the
peak torque ≤ T_m,max, the peak power ≤ P_allow and the mean thrust is at least the required
forward thrust (force_x ≤ −thrust_min).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from fish_twin.model.cycles import cycle_peak
from fish_twin.model.mission import Mission, MissionError
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.steady_state import default_steps_per_cycle, periodic_steady_state
from fish_twin.model.stiffness import (
    VarianceQuadratic,
    aes_stiffness,
    aes_stiffness_bounds,
    aes_thickness,
    optimal_aes_stiffness,
    pes_stiffness,
)

__all__ = ["DesignObjective", "DesignPoint", "DesignResult", "Mission", "MissionError", "design", "pareto_front",
           "schedule"]


class DesignObjective(str, enum.Enum):
    """What the mission's spines minimise."""

    VARIANCE = "variance"
    """Σ w_i var(P_m,i) [W²] (M13 over the mission)."""
    PEAK_POWER = "peak-power"
    """max_i max_t P_m,i [W] (the motor's limit, M20)."""
    MEAN_POWER = "mean-power"
    """Σ w_i mean(P_m,i) [W] (independent of κ1)."""


@dataclass(frozen=True)
class DesignPoint:
    """One (AES, PES) stock pair over the mission; per-frequency arrays follow the mission's order.

    Stiffness in N m, thickness in m, power in W, variance in W², torque in N m, thrust in N
    (negative = forward).
    """

    aes_thickness: float
    aes_stiffness: float
    pes_thickness: float
    pes_stiffness: float
    variance: float
    peak_power: float
    mean_power: float
    mean_thrust: float
    peak_torque: float
    feasible: bool
    reason: str
    per_frequency: dict[str, np.ndarray]

    def objective(self, objective: DesignObjective) -> float:
        """The value of ``objective`` at this pair."""
        return {DesignObjective.VARIANCE: self.variance, DesignObjective.PEAK_POWER: self.peak_power,
                DesignObjective.MEAN_POWER: self.mean_power}[objective]


@dataclass(frozen=True)
class DesignResult:
    """Every evaluated pair, the best feasible one, and the continuous mission κ1* per PES stock."""

    mission: Mission
    objective: DesignObjective
    points: list[DesignPoint]
    best: DesignPoint | None
    continuous_optimum: dict[float, float]      # PES thickness [m] → mission κ1* [N m] within the bounds


_BATCH_CONDITIONS = 120
"""Conditions per steady-state batch in ``design``: numpy stays efficient, memory bounded."""


@dataclass(frozen=True)
class _PesBatch:
    a: np.ndarray          # (F, N) A of P = A + κ1 B [W]
    b: np.ndarray          # (F, N) B [rad²/s]
    t0: np.ndarray         # (F, N) T_m at κ1 = 0 [N m]
    t1: np.ndarray         # (F, N) ∂T_m/∂κ1 [rad]
    thrust: np.ndarray     # (F,) mean force_x [N]
    lower: np.ndarray      # (F,) κ1_min [N m]
    upper: float           # κ1_max [N m]


def _pes_batch(params: FishParams, mission: Mission, k2: float, convention: ModelConvention | None) -> _PesBatch:
    return _pes_batches(params, mission, [k2], convention)[0]


def _pes_batches(params: FishParams, mission: Mission, pes: Sequence[float], convention: ModelConvention | None,
                 *, workers: int = 1) -> list[_PesBatch]:
    """The steady states of every (f_i, κ2_j) [Hz, N m] as one batch, per κ2 in ``pes`` order.

    All conditions share one grid (the finest any of them needs, N of
    :func:`default_steps_per_cycle`), so the answer does not depend on ``workers``: with more
    than one, the κ2 values are split into that many batches run in threads (the integrator is
    compiled and releases the GIL; large numpy operations do too).
    """
    f = np.asarray(mission.frequencies_hz)
    k2 = np.asarray([float(x) for x in pes])
    steps = default_steps_per_cycle(params, np.repeat(f[None, :], k2.size, 0).ravel(), np.repeat(k2, f.size))

    def run(chunk: np.ndarray) -> list[_PesBatch]:
        ff, kk = np.tile(f, chunk.size), np.repeat(chunk, f.size)
        traj = periodic_steady_state(params, ff, kk, steps_per_cycle=steps)
        a, b = traj.power_split(convention)
        t0 = traj.motor_torque(0.0, convention)
        t1 = traj.motor_torque(1.0, convention) - t0
        lower, upper = aes_stiffness_bounds(params, ff, kk, traj)
        thrust = np.mean(traj.loads.force_x, axis=-1)
        lower = np.asarray(lower)
        n = f.size
        return [_PesBatch(a[i * n:(i + 1) * n], b[i * n:(i + 1) * n], t0[i * n:(i + 1) * n],
                          t1[i * n:(i + 1) * n], thrust[i * n:(i + 1) * n], lower[i * n:(i + 1) * n], float(upper))
                for i in range(chunk.size)]

    def run_all(share: np.ndarray) -> list[_PesBatch]:
        # batches of at most _BATCH_CONDITIONS: the trajectories' memory stays bounded
        per = max(1, _BATCH_CONDITIONS // f.size)
        return [batch for i in range(0, share.size, per) for batch in run(share[i:i + per])]

    shares = [c for c in np.array_split(k2, max(1, min(workers, k2.size))) if c.size]
    if len(shares) == 1:
        return run_all(shares[0])
    with ThreadPoolExecutor(max_workers=len(shares)) as pool:
        return [batch for part in pool.map(run_all, shares) for batch in part]


def mission_quadratic(batch: _PesBatch, mission: Mission) -> VarianceQuadratic:
    """Σ w_i var(A_i + κ1 B_i) as a quadratic in κ1 (M13 over the mission)."""
    per = VarianceQuadratic.from_samples(batch.a, batch.b)
    w = np.asarray(mission.weights)
    return VarianceQuadratic(float(np.sum(w * per.var_a)), float(np.sum(w * per.cov_ab)), float(np.sum(w * per.var_b)))


def _evaluate(params: FishParams, batch: _PesBatch, mission: Mission, d1: float, d2: float, k2: float, *,
              torque_max: float, power_max: float, thrust_min: float) -> DesignPoint:
    k1 = float(aes_stiffness(params, d1))
    w = np.asarray(mission.weights)
    p = batch.a + k1 * batch.b
    var_f, mean_f = p.var(-1), p.mean(-1)
    peak_f = cycle_peak(p)
    torque_f = cycle_peak(np.abs(batch.t0 + k1 * batch.t1))
    thrust = float(np.sum(w * batch.thrust))
    reasons = []
    if k1 < float(np.max(batch.lower)):
        reasons.append(f"κ1 {k1:.4g} < κ1_min {float(np.max(batch.lower)):.4g} N m (buckling)")
    if k1 > batch.upper:
        reasons.append(f"κ1 {k1:.4g} > κ1_max {batch.upper:.4g} N m")
    if float(np.max(torque_f)) > torque_max:
        reasons.append(f"peak torque {float(np.max(torque_f)):.3g} > {torque_max:g} N m")
    if float(np.max(peak_f)) > power_max:
        reasons.append(f"peak power {float(np.max(peak_f)):.4g} > {power_max:g} W")
    if thrust > -thrust_min:
        reasons.append(f"mean thrust {-thrust:.3g} N forward < the required {thrust_min:g} N")
    return DesignPoint(
        aes_thickness=d1, aes_stiffness=k1, pes_thickness=d2, pes_stiffness=k2,
        variance=float(np.sum(w * var_f)), peak_power=float(np.max(peak_f)), mean_power=float(np.sum(w * mean_f)),
        mean_thrust=thrust, peak_torque=float(np.max(torque_f)), feasible=not reasons, reason="; ".join(reasons),
        per_frequency={"frequency_hz": np.asarray(mission.frequencies_hz), "weight": w, "variance": var_f,
                       "mean_power": mean_f, "peak_power": peak_f, "peak_torque": torque_f,
                       "mean_thrust": batch.thrust, "aes_stiffness_min": batch.lower})


def design(params: FishParams, mission: Mission, *, aes_thicknesses: Sequence[float],
           pes_thicknesses: Sequence[float], objective: DesignObjective = DesignObjective.VARIANCE,
           torque_max: float | None = None, power_max: float | None = None, thrust_min: float = 0.0,
           convention: ModelConvention | None = None, workers: int = 1) -> DesignResult:
    """The best (AES, PES) stock pair [m] for ``mission`` under the constraints (see the module docstring).

    ``torque_max`` [N m] and ``power_max`` [W] default to the fish's T_m,max and P_allow;
    ``thrust_min`` [N] is the forward mean thrust required over the mission. Ties in the
    objective (the mean power does not depend on κ1) go to the smaller variance. Every (f, κ2)
    steady state is computed in one batch, split over ``workers`` threads.
    """
    torque_max = params.motor.torque_max if torque_max is None else torque_max
    power_max = params.motor.power_allowable if power_max is None else power_max
    if not aes_thicknesses or not pes_thicknesses:
        raise MissionError("the stock needs at least one AES and one PES thickness")
    points: list[DesignPoint] = []
    continuous: dict[float, float] = {}
    pes_values = [float(pes_stiffness(params, d2)) for d2 in pes_thicknesses]
    batches = _pes_batches(params, mission, pes_values, convention, workers=workers)
    for d2, k2, batch in zip(pes_thicknesses, pes_values, batches, strict=True):
        lo, hi = float(np.max(batch.lower)), batch.upper
        continuous[float(d2)] = (float(optimal_aes_stiffness(mission_quadratic(batch, mission), lo, hi))
                                 if lo <= hi else math.nan)
        points += [_evaluate(params, batch, mission, float(d1), k2=k2, d2=float(d2), torque_max=torque_max,
                             power_max=power_max, thrust_min=thrust_min) for d1 in aes_thicknesses]
    feasible = [p for p in points if p.feasible]
    best = min(feasible, key=lambda p: (p.objective(objective), p.variance)) if feasible else None
    return DesignResult(mission, objective, points, best, continuous)


def pareto_front(points: Sequence[DesignPoint], objective: DesignObjective) -> list[DesignPoint]:
    """The feasible pairs no other feasible pair beats in mean power, ``objective`` and forward thrust."""
    def key(p: DesignPoint) -> tuple[float, float, float]:
        second = p.peak_power if objective is DesignObjective.PEAK_POWER else p.variance
        return p.mean_power, second, p.mean_thrust          # all three: smaller is better

    feasible = [p for p in points if p.feasible]
    front = []
    for p in feasible:
        kp = key(p)
        dominated = any(all(x <= y for x, y in zip(key(q), kp, strict=True)) and key(q) != kp for q in feasible)
        if not dominated:
            front.append(p)
    return front


@dataclass(frozen=True)
class ScheduleRow:
    """κ1*(f) at one frequency [Hz]: bounds and optimum [N m], its thickness [m], the snapped choice."""

    frequency_hz: float
    aes_stiffness_min: float
    aes_stiffness_max: float
    aes_stiffness_optimal: float
    aes_thickness_optimal: float
    snapped_stiffness: float
    variance_optimal: float
    variance_snapped: float
    variance_rigid: float


def schedule(params: FishParams, frequencies_hz: Sequence[float], pes_stiffness_value: float, *,
             available: Sequence[float] = (), convention: ModelConvention | None = None) -> list[ScheduleRow]:
    """κ1*(f) over ``frequencies_hz`` at κ2 [N m], within the bounds (M14, M17, M18), one batch.

    ``available`` [N m], if given, is the discrete set a variable-stiffness AES can take: each
    frequency snaps to the available value inside the bounds with the least variance (the
    objective is convex, so it is one of the two neighbours of κ1*; NaN if none fits).
    """
    f = np.asarray([float(x) for x in frequencies_hz])
    if f.size == 0 or np.any(~np.isfinite(f)) or np.any(f <= 0):
        raise MissionError(f"schedule frequencies must be finite and > 0 Hz, got {list(frequencies_hz)}")
    traj = periodic_steady_state(params, f, np.full(f.shape, pes_stiffness_value))
    a, b = traj.power_split(convention)
    quad = VarianceQuadratic.from_samples(a, b)
    lower, upper = aes_stiffness_bounds(params, f, np.full(f.shape, pes_stiffness_value), traj)
    lower = np.asarray(lower)
    k_star = np.asarray(optimal_aes_stiffness(quad, lower, upper))
    options = np.asarray(sorted(float(x) for x in available))
    rows = []
    for i in range(f.size):
        q = VarianceQuadratic(float(quad.var_a[i]), float(quad.cov_ab[i]), float(quad.var_b[i]))
        snapped = math.nan
        inside = options[(options >= lower[i]) & (options <= upper)] if options.size else options
        if inside.size:
            snapped = float(inside[np.argmin(np.asarray(q.variance(inside)))])
        rows.append(ScheduleRow(float(f[i]), float(lower[i]), float(upper), float(k_star[i]),
                                float(aes_thickness(params, float(k_star[i]))), snapped,
                                float(q.variance(float(k_star[i]))),
                                float(q.variance(snapped)) if math.isfinite(snapped) else math.nan, float(q.var_a)))
    return rows
