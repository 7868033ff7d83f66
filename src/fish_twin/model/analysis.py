"""Design analysis: cycle metrics, κ1 tuning, maps over f × PES, highest safe frequency (M13–M20).

Everything here stands on :func:`steady_state.periodic_steady_state`, batched over conditions.
One steady state per (f, κ2) serves every κ1, because κ1 never changes the motion (MODEL.md §5).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from fish_twin.model.cycles import cycle_peak
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.steady_state import Trajectory, periodic_steady_state, simulate_from_rest
from fish_twin.model.stiffness import (
    VarianceQuadratic,
    aes_stiffness_bounds,
    aes_stiffness_max,
    aes_thickness,
    critical_force,
    optimal_aes_stiffness,
    peak_to_peak,
    peak_to_peak_optimum,
    pes_stiffness,
    stock_thickness,
)

__all__ = [
    "CycleMetrics",
    "MaxFrequency",
    "Objective",
    "StiffnessMap",
    "TuneResult",
    "aes_max_frequency",
    "amplitude",
    "cycle_metrics",
    "from_rest_amplitudes",
    "max_safe_frequency",
    "phase_lag",
    "stiffness_map",
    "tune",
    "tune_from_quadratic",
]


class Objective(str, enum.Enum):
    """What κ1 minimises: the variance of P_m (M14) or its peak-to-peak swing (M15)."""

    VARIANCE = "variance"
    PEAK_TO_PEAK = "peak-to-peak"


def amplitude(x: np.ndarray, periodic: bool = True) -> np.ndarray:
    """Half the peak-to-peak value over the last axis [same unit as x].

    ``periodic``: ``x`` holds one whole cycle and the extremes are refined (:func:`cycle_peak`).
    """
    if periodic:
        return np.asarray(0.5 * (cycle_peak(x) + cycle_peak(-np.asarray(x))))
    return np.asarray(0.5 * (np.max(x, axis=-1) - np.min(x, axis=-1)))


def _fundamental(x: np.ndarray, phase: np.ndarray) -> np.ndarray:
    return np.asarray(np.sum(x * np.exp(-1j * phase), axis=-1))


def phase_lag(lead: np.ndarray, lag: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Phase of ``lead``'s fundamental minus ``lag``'s [rad], wrapped to (−π, π].

    Both are sampled at motor angles ``phase`` over one whole cycle.
    """
    d = np.angle(_fundamental(lead, phase)) - np.angle(_fundamental(lag, phase))
    return np.asarray(np.angle(np.exp(1j * d)))


@dataclass(frozen=True)
class CycleMetrics:
    """Steady-state metrics at (f, κ1, κ2) over one whole cycle; every field is an array (B,).

    Units: W for power, N m for torques and stiffnesses, rad for angles, N for thrust, J for energy.
    ``phase_lag`` is θ1's fundamental phase minus θ2's (φs); ``phase_lag_s`` θ1's minus θs's.
    """

    frequency_hz: np.ndarray
    aes_stiffness: np.ndarray
    pes_stiffness: np.ndarray
    power_mean: np.ndarray
    power_var: np.ndarray
    power_min: np.ndarray
    power_max: np.ndarray
    torque_mean: np.ndarray
    torque_var: np.ndarray
    torque_min: np.ndarray
    torque_max: np.ndarray
    amp_theta1: np.ndarray
    amp_theta2: np.ndarray
    amp_theta_s: np.ndarray
    phase_lag: np.ndarray
    phase_lag_s: np.ndarray
    thrust_mean: np.ndarray
    joint_torque_peak: np.ndarray
    aes_energy_max: np.ndarray
    critical_force: np.ndarray
    aes_stiffness_min: np.ndarray
    aes_stiffness_max: np.ndarray

    def row(self, i: int = 0) -> dict[str, float]:
        """Condition ``i`` as plain floats (for YAML/CSV)."""
        return {k: float(np.asarray(v)[i]) for k, v in asdict(self).items()}


def cycle_metrics(traj: Trajectory, aes_stiffness: Any,
                  convention: ModelConvention | None = None) -> CycleMetrics:
    """Metrics of a steady trajectory for the installed AES stiffness κ1 [N m] (scalar or (B,))."""
    if not traj.steady:
        raise ValueError("cycle_metrics needs a steady trajectory (whole cycles)")
    k1 = np.broadcast_to(np.asarray(aes_stiffness, dtype=float), traj.frequency_hz.shape)
    power = traj.motor_power(k1, convention)
    torque = traj.motor_torque(k1, convention)
    ld = traj.loads
    f_cr = critical_force(traj)
    lower, upper = aes_stiffness_bounds(traj.params, traj.frequency_hz, traj.pes_stiffness, traj)
    return CycleMetrics(
        frequency_hz=traj.frequency_hz, aes_stiffness=np.array(k1), pes_stiffness=traj.pes_stiffness,
        power_mean=power.mean(-1), power_var=power.var(-1), power_min=-cycle_peak(-power),
        power_max=cycle_peak(power), torque_mean=torque.mean(-1), torque_var=torque.var(-1),
        torque_min=-cycle_peak(-torque), torque_max=cycle_peak(torque),
        amp_theta1=amplitude(np.asarray(ld.theta1)), amp_theta2=amplitude(np.asarray(ld.theta2)),
        amp_theta_s=amplitude(np.asarray(ld.theta_s)),
        phase_lag=phase_lag(np.asarray(ld.theta1), np.asarray(ld.theta2), traj.phase),
        phase_lag_s=phase_lag(np.asarray(ld.theta1), np.asarray(ld.theta_s), traj.phase),
        thrust_mean=np.mean(ld.force_x, axis=-1),
        joint_torque_peak=cycle_peak(np.abs(np.asarray(ld.joint_torque))),
        aes_energy_max=cycle_peak(traj.aes_energy(k1)),
        critical_force=f_cr,
        aes_stiffness_min=np.asarray(lower),
        aes_stiffness_max=np.full(traj.frequency_hz.shape, upper),
    )


def from_rest_amplitudes(params: FishParams, frequency_hz: float, pes_stiffness: Any,
                         window_s: float = 1.0) -> dict[str, np.ndarray]:
    """Half peak-to-peak of θ1, θ2, θs over the first ``window_s`` seconds from rest [rad]."""
    traj = simulate_from_rest(params, frequency_hz, pes_stiffness, window_s)
    ld = traj.loads
    return {name: amplitude(np.asarray(getattr(ld, name[4:])), periodic=False)
            for name in ("amp_theta1", "amp_theta2", "amp_theta_s")}


@dataclass(frozen=True)
class TuneResult:
    """The optimal AES for one condition (MODEL.md §5–§6). Stiffness N m, thickness m, variance W².

    ``objective_*`` are in the objective's unit (W² for variance, W for peak-to-peak);
    ``variance_*`` are always var(P_m). NaN stock fields mean no stock step fits the bounds.
    """

    frequency_hz: float
    pes_stiffness: float
    convention: str
    objective: str
    aes_stiffness_optimal: float
    aes_thickness_optimal: float
    clipped: bool
    aes_stiffness_min: float
    aes_stiffness_max: float
    stock_thickness: float
    stock_stiffness: float
    stock_objective: float
    stock_variance: float
    objective_optimal: float
    objective_rigid: float
    variance_optimal: float
    variance_rigid: float
    eta_r: float
    eta_a: float
    power_mean: float

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (for YAML reports)."""
        return asdict(self)


def tune_from_quadratic(params: FishParams, quadratic: VarianceQuadratic, *, frequency_hz: float,
                        pes_stiffness: float, lower: float, upper: float, power_mean: float,
                        convention: ModelConvention | None = None,
                        objective: Objective = Objective.VARIANCE,
                        samples: tuple[np.ndarray, np.ndarray] | None = None) -> TuneResult:
    """κ1*, its stock thickness and the variance decline from the moments of A and B (M13–M16, M19).

    ``samples`` (A, B over whole cycles) are needed for the peak-to-peak objective only.
    η_r = (var A − var*)/var A and η_a = var A − var* compare with the rigid spine, κ1 = 0.
    """
    conv = params.model.model_convention if convention is None else convention
    fn: Callable[[float], float]
    if objective is Objective.VARIANCE:
        k_star = float(optimal_aes_stiffness(quadratic, lower, upper))
        clipped = not (lower < float(quadratic.unconstrained_optimum) < upper)

        def fn(k: float) -> float:
            return float(quadratic.variance(k))
    else:
        if samples is None:
            raise ValueError("the peak-to-peak objective needs the A and B samples")
        a, b = samples
        k_star = peak_to_peak_optimum(a, b, lower, upper)
        clipped = bool(np.isclose(k_star, lower) or np.isclose(k_star, upper))

        def fn(k: float) -> float:
            return float(peak_to_peak(a, b, k))
    stock = stock_thickness(params, k_star, lower, upper, fn)
    var_star = float(quadratic.variance(k_star))
    var_rigid = float(quadratic.var_a)
    return TuneResult(
        frequency_hz=float(frequency_hz), pes_stiffness=float(pes_stiffness), convention=conv.value,
        objective=objective.value, aes_stiffness_optimal=k_star,
        aes_thickness_optimal=float(aes_thickness(params, k_star)), clipped=clipped,
        aes_stiffness_min=float(lower), aes_stiffness_max=float(upper),
        stock_thickness=stock.thickness, stock_stiffness=stock.stiffness, stock_objective=stock.objective,
        stock_variance=(float(quadratic.variance(stock.stiffness))
                        if math.isfinite(stock.stiffness) else math.nan),
        objective_optimal=fn(k_star), objective_rigid=fn(0.0),
        variance_optimal=var_star, variance_rigid=var_rigid,
        eta_r=(var_rigid - var_star) / var_rigid if var_rigid > 0 else 0.0,
        eta_a=var_rigid - var_star, power_mean=float(power_mean))


def tune(params: FishParams, frequency_hz: float, pes_stiffness: float, *,
         objective: Objective = Objective.VARIANCE, convention: ModelConvention | None = None,
         traj: Trajectory | None = None) -> TuneResult:
    """The optimal AES stiffness at (f [Hz], κ2 [N m]) from one steady state (M14/M15, M17–M19)."""
    traj = traj or periodic_steady_state(params, frequency_hz, pes_stiffness)
    a, b = traj.power_split(convention)
    quad = VarianceQuadratic.from_samples(a[0], b[0])
    lower, upper = aes_stiffness_bounds(params, frequency_hz, pes_stiffness, traj)
    return tune_from_quadratic(params, quad, frequency_hz=frequency_hz, pes_stiffness=pes_stiffness,
                               lower=lower, upper=upper, power_mean=float(a[0].mean()),
                               convention=convention, objective=objective, samples=(a[0], b[0]))


@dataclass(frozen=True)
class StiffnessMap:
    """Maps over frequency (rows) × PES thickness (columns); each field is (F, K).

    κ in N m, variance in W², power in W, angles in rad; ``phase_lag`` is φs (θ1 minus θ2).
    """

    frequency_hz: np.ndarray
    pes_thickness: np.ndarray
    pes_stiffness: np.ndarray
    aes_stiffness_optimal: np.ndarray
    variance_optimal: np.ndarray
    variance_rigid: np.ndarray
    eta_r: np.ndarray
    eta_a: np.ndarray
    power_mean: np.ndarray
    joint_torque_peak: np.ndarray
    amp_theta_s: np.ndarray
    phase_lag: np.ndarray
    aes_stiffness_min: np.ndarray
    aes_stiffness_max: float
    convention: str

    FIELDS = ("aes_stiffness_optimal", "variance_optimal", "variance_rigid", "eta_r", "eta_a",
              "power_mean", "joint_torque_peak", "amp_theta_s", "phase_lag", "aes_stiffness_min")


def stiffness_map(params: FishParams, frequencies_hz: Sequence[float], pes_thicknesses: Sequence[float],
                  convention: ModelConvention | None = None, *, rows_per_batch: int | None = None,
                  progress: Callable[[int, int], None] | None = None) -> StiffnessMap:
    """κ1*, variances, η, mean power, peak τJ1, θs amplitude and φs over f × d_T2 [m].

    All conditions integrate as one batch, or ``rows_per_batch`` frequencies at a time with
    ``progress(done_rows, total_rows)`` called after each batch.
    """
    f = np.asarray(frequencies_hz, dtype=float).reshape(-1)
    d2 = np.asarray(pes_thicknesses, dtype=float).reshape(-1)
    k2 = np.asarray(pes_stiffness(params, d2), dtype=float).reshape(-1)
    step = rows_per_batch or f.size
    parts: list[dict[str, np.ndarray]] = []
    for start in range(0, f.size, step):
        parts.append(_map_rows(params, f[start:start + step], k2, convention))
        if progress is not None:
            progress(min(start + step, f.size), f.size)
    rows = {name: np.concatenate([p[name] for p in parts]) for name in StiffnessMap.FIELDS}
    conv = params.model.model_convention if convention is None else convention
    return StiffnessMap(frequency_hz=f, pes_thickness=d2, pes_stiffness=k2,
                        aes_stiffness_max=aes_stiffness_max(params), convention=conv.value, **rows)


def _map_rows(params: FishParams, f: np.ndarray, k2: np.ndarray,
              convention: ModelConvention | None) -> dict[str, np.ndarray]:
    ff, kk = np.meshgrid(f, k2, indexing="ij")
    traj = periodic_steady_state(params, ff.ravel(), kk.ravel())
    a, b = traj.power_split(convention)
    quad = VarianceQuadratic.from_samples(a, b)
    lower, upper = aes_stiffness_bounds(params, ff.ravel(), kk.ravel(), traj)
    k_star = np.asarray(optimal_aes_stiffness(quad, lower, upper))
    var_star = np.asarray(quad.variance(k_star))
    var_rigid = np.asarray(quad.var_a)
    ld = traj.loads
    values = {
        "aes_stiffness_optimal": k_star, "variance_optimal": var_star, "variance_rigid": var_rigid,
        "eta_r": (var_rigid - var_star) / var_rigid, "eta_a": var_rigid - var_star,
        "power_mean": a.mean(-1), "joint_torque_peak": cycle_peak(np.abs(np.asarray(ld.joint_torque))),
        "amp_theta_s": amplitude(np.asarray(ld.theta_s)),
        "phase_lag": phase_lag(np.asarray(ld.theta1), np.asarray(ld.theta2), traj.phase),
        "aes_stiffness_min": lower,
    }
    return {name: np.asarray(v).reshape(ff.shape) for name, v in values.items()}


@dataclass(frozen=True)
class MaxFrequency:
    """Highest safe frequency (M20): max_cycle P_m ≤ P_allow, AES at κ1*(f) vs the rigid spine.

    Frequencies in Hz, power in W, thrust in N (mean over a cycle, negative = forward).
    ``*_reached`` is False when the limit was not hit below the search's upper frequency.
    """

    pes_stiffness: float
    power_allowable: float
    aes_frequency_hz: float
    aes_reached: bool
    aes_stiffness_at_max: float
    aes_thrust: float
    rigid_frequency_hz: float
    rigid_reached: bool
    rigid_thrust: float
    aes_peak_power_at_rigid_max: float
    peak_power_saved: float
    frequency_gain: float
    convention: str


def _peak_powers(params: FishParams, f: np.ndarray, k2: float, convention: ModelConvention | None,
                 initial_state: tuple[np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """(peak P_m with κ1*(f), peak P_m rigid, κ1*(f), mean thrust, steady (q2(0), q̇2(0))) per frequency."""
    traj = periodic_steady_state(params, f, k2, initial_state=initial_state)
    a, b = traj.power_split(convention)
    quad = VarianceQuadratic.from_samples(a, b)
    k_star = np.asarray(optimal_aes_stiffness(quad, *aes_stiffness_bounds(params, f, k2, traj)))
    state = (np.asarray(traj.state.q2)[:, 0], np.asarray(traj.state.q2_rate)[:, 0])
    return (cycle_peak(a + k_star[:, None] * b), cycle_peak(a), k_star,
            np.mean(traj.loads.force_x, axis=-1), state)


class _PeakSearch:
    """The first frequency of a grid where a peak power passes P_allow, refined by Brent's method (M20).

    The grid is one batch; each refinement step starts its shooting from the steady state of the
    nearest frequency solved so far (q̇2 scaled by the ratio of frequencies), not from scratch.
    """

    def __init__(self, params: FishParams, pes_stiffness: float, f_low: float, f_high: float,
                 convention: ModelConvention | None) -> None:
        self.params, self.k2, self.convention = params, float(pes_stiffness), convention
        self.limit = params.motor.power_allowable
        self.grid = np.linspace(f_low, f_high, 40)
        peak_aes, peak_rigid, _, _, (q, v) = _peak_powers(params, self.grid, self.k2, convention)
        self.peaks = (peak_aes, peak_rigid)
        self.solved: list[tuple[float, float, float]] = [(float(f), float(a), float(b))
                                                         for f, a, b in zip(self.grid, q, v, strict=True)]

    def at(self, f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """_peak_powers at one frequency [Hz], warm-started from the nearest one solved."""
        near, q, v = min(self.solved, key=lambda s: abs(s[0] - f))
        out = _peak_powers(self.params, np.array([f]), self.k2, self.convention,
                           initial_state=(np.array([q]), np.array([v * f / near])))
        self.solved.append((f, float(out[4][0][0]), float(out[4][1][0])))
        return out[:4]

    def first_crossing(self, column: int) -> tuple[float, bool]:
        """(frequency [Hz], reached) for the AES at κ1*(f) (column 0) or the rigid spine (1)."""
        over = np.nonzero(self.peaks[column] > self.limit)[0]
        if over.size == 0:
            return float(self.grid[-1]), False
        i = int(over[0])
        if i == 0:
            return float(self.grid[0]), True
        from scipy.optimize import brentq  # here: at module level its import (1.2 s) delays every node's start

        def excess(x: float) -> float:
            return float(self.at(x)[column][0] - self.limit)
        return float(brentq(excess, self.grid[i - 1], self.grid[i], xtol=1e-6)), True


def aes_max_frequency(params: FishParams, pes_stiffness: float, *, f_low: float = 0.5, f_high: float = 20.0,
                      convention: ModelConvention | None = None) -> float:
    """f_max [Hz] with the AES at κ1*(f) alone (M20): :func:`max_safe_frequency`'s ``aes_frequency_hz``."""
    return _PeakSearch(params, pes_stiffness, f_low, f_high, convention).first_crossing(0)[0]


def max_safe_frequency(params: FishParams, pes_stiffness: float, *, f_low: float = 0.5,
                       f_high: float = 20.0, convention: ModelConvention | None = None) -> MaxFrequency:
    """The highest f [Hz] whose peak motor power stays within P_allow, for the AES and rigid (M20).

    A batch over a grid brackets the first crossing; Brent's method refines it to 1e-6 Hz.
    """
    search = _PeakSearch(params, pes_stiffness, f_low, f_high, convention)
    limit = search.limit
    f_aes, aes_ok = search.first_crossing(0)
    f_rig, rig_ok = search.first_crossing(1)
    _, _, ka, ta = search.at(f_aes)
    pr_at_rig, rigid_peak, _, tr = search.at(f_rig)
    conv = params.model.model_convention if convention is None else convention
    return MaxFrequency(
        pes_stiffness=float(pes_stiffness), power_allowable=limit,
        aes_frequency_hz=f_aes, aes_reached=aes_ok, aes_stiffness_at_max=float(ka[0]),
        aes_thrust=float(ta[0]), rigid_frequency_hz=f_rig, rigid_reached=rig_ok, rigid_thrust=float(tr[0]),
        aes_peak_power_at_rigid_max=float(pr_at_rig[0]), peak_power_saved=float(rigid_peak[0] - pr_at_rig[0]),
        frequency_gain=f_aes / f_rig, convention=conv.value)
