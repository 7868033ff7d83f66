"""Spine stiffness: bounds (M17, M18), optimal AES stiffness (M13–M16, M19); thickness ↔ κ from :mod:`.spine`.

The variance of P_m = A + κ1·B is the convex quadratic var A + 2κ1 cov(A,B) + κ1² var B (M13),
so its bounded minimiser is exact in closed form (M14); the peak-to-peak objective is convex and
piecewise linear in κ1 and is minimised exactly as a small linear programme (M15).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fish_twin.model.cycles import cycle_peak
from fish_twin.model.kinematics import reel_from_motor_angle
from fish_twin.model.params import FishParams
from fish_twin.model.spine import (
    aes_stiffness,
    aes_thickness,
    pes_stiffness,
    pes_thickness,
    spine_stiffness,
    spine_thickness,
)
from fish_twin.model.steady_state import Trajectory, periodic_steady_state

__all__ = [
    "StockChoice",
    "VarianceQuadratic",
    "aes_stiffness",
    "aes_stiffness_bounds",
    "aes_stiffness_max",
    "aes_stiffness_min",
    "aes_thickness",
    "critical_force",
    "optimal_aes_stiffness",
    "peak_to_peak",
    "peak_to_peak_optimum",
    "pes_stiffness",
    "pes_thickness",
    "spine_stiffness",
    "spine_thickness",
    "stock_thickness",
    "variance_range",
]


def aes_stiffness_max(params: FishParams) -> float:
    """κ1_max = T_m,max / max_cycle(β g dφD/dφm) [N m] (M17, statics: τJ1 = 0, φ̈D = 0).

    The maximum over the motor angle is bracketed on a grid and refined to machine precision.
    """
    a, g = params.transmission.eccentric_ratio, params.transmission.reel_ratio

    def lever(phi_m: Any) -> Any:
        angle, ratio, _ = reel_from_motor_angle(phi_m, a)
        return g * g * angle * ratio        # β g dφD/dφm with β = g φD

    from scipy.optimize import minimize_scalar  # here: the import (1.2 s) would delay every node's start

    grid = np.linspace(0.0, math.pi, 2049)
    i = int(np.argmax(lever(grid)))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    best = minimize_scalar(lambda x: -float(lever(x)), bounds=(lo, hi), method="bounded",
                           options={"xatol": 1e-13})
    peak = max(float(-best.fun), float(lever(grid[i])))
    return params.motor.torque_max / peak


def aes_stiffness_min(params: FishParams, critical_force: Any) -> Any:
    """κ1_min = μ² l_T1 F_cr / π² [N m] (M18, Euler buckling of the AES).

    ``critical_force`` F_cr [N] is the peak over a steady cycle of |F_ad,2 · e1| (compression).
    """
    s = params.spine
    return s.buckling_length_factor**2 * s.aes_length * np.asarray(critical_force) / math.pi**2


def critical_force(trajectory: Trajectory) -> np.ndarray:
    """F_cr = max over the steady cycle of |x-component in frame 1 of F_ad,2| [N] (M18), shape (B,)."""
    return cycle_peak(np.abs(trajectory.loads.fin_axial_force))


def aes_stiffness_bounds(params: FishParams, frequency_hz: Any, pes_stiffness: Any,
                         trajectory: Trajectory | None = None) -> tuple[Any, float]:
    """The admissible AES stiffness range (κ1_min, κ1_max) [N m] at (f, κ2) (M17, M18).

    Parameters
    ----------
    params : FishParams
        The fish.
    frequency_hz : float or array (B,)
        Tail-beat frequency f [Hz].
    pes_stiffness : float or array (B,)
        PES stiffness κ2 [N m], broadcast against ``frequency_hz``.
    trajectory : Trajectory, optional
        The periodic steady state at these conditions, if already computed (else it is).

    Returns
    -------
    lower : float, or array (B,) for array inputs
        κ1_min [N m] from Euler buckling under the peak fin load F_cr of the steady cycle (M18).
    upper : float
        κ1_max [N m] from the motor's torque limit in statics (M17); independent of (f, κ2).
    """
    traj = trajectory if trajectory is not None else periodic_steady_state(params, frequency_hz, pes_stiffness)
    lower = np.asarray(aes_stiffness_min(params, critical_force(traj)), dtype=float)
    scalar = np.ndim(frequency_hz) == 0 and np.ndim(pes_stiffness) == 0
    return (float(lower[0]) if scalar else lower), aes_stiffness_max(params)


@dataclass(frozen=True)
class VarianceQuadratic:
    """var(P_m)(κ1) = var A + 2κ1 cov(A,B) + κ1² var B (M13); fields may be arrays [W², W·rad²/s, rad⁴/s²]."""

    var_a: Any
    cov_ab: Any
    var_b: Any

    @classmethod
    def from_samples(cls, a: np.ndarray, b: np.ndarray) -> VarianceQuadratic:
        """Moments over the last axis of samples of A and B taken over whole cycles."""
        da = a - a.mean(axis=-1, keepdims=True)
        db = b - b.mean(axis=-1, keepdims=True)
        return cls(np.mean(da * da, axis=-1), np.mean(da * db, axis=-1), np.mean(db * db, axis=-1))

    def variance(self, aes_stiffness: Any) -> Any:
        """var(P_m) [W²] at κ1 [N m] (M13)."""
        k = np.asarray(aes_stiffness, dtype=float)
        return np.maximum(self.var_a + 2.0 * k * self.cov_ab + k * k * self.var_b, 0.0)

    @property
    def unconstrained_optimum(self) -> Any:
        """−cov(A,B)/var B [N m], the stationary point of M13."""
        return -np.asarray(self.cov_ab) / np.asarray(self.var_b)


def optimal_aes_stiffness(quadratic: VarianceQuadratic, lower: Any = 0.0, upper: Any = math.inf) -> Any:
    """κ1* = clip(−cov(A,B)/var B, κ1_min, κ1_max) [N m] (M14; exact since M13 is convex)."""
    return np.clip(quadratic.unconstrained_optimum, lower, upper)


def variance_range(quadratic: VarianceQuadratic, variance_max: float, lower: float = 0.0,
                   upper: float = math.inf) -> tuple[float, float] | None:
    """The κ1 interval [N m] where var(P_m) ≤ ``variance_max`` [W²], within the bounds (M16).

    ``None`` when no κ1 within the bounds reaches the variance.
    """
    qa, qb, qc = float(quadratic.var_b), 2.0 * float(quadratic.cov_ab), float(quadratic.var_a) - variance_max
    disc = qb * qb - 4.0 * qa * qc
    if qa <= 0.0 or disc < 0.0:
        return None
    root = math.sqrt(disc)
    # Numerically stable roots of qa k² + qb k + qc = 0.
    t = -0.5 * (qb + math.copysign(root, qb))
    roots = sorted([t / qa, qc / t if t != 0.0 else -qb / (2.0 * qa)])
    lo, hi = max(roots[0], lower), min(roots[1], upper)
    return (lo, hi) if lo <= hi else None


def peak_to_peak(a: np.ndarray, b: np.ndarray, aes_stiffness: Any) -> Any:
    """max_t P_m − min_t P_m [W] with P_m = A + κ1·B over the samples' last axis (M15)."""
    k = np.asarray(aes_stiffness, dtype=float)[..., None]
    p = a + k * b
    return np.max(p, axis=-1) - np.min(p, axis=-1)


def peak_to_peak_optimum(a: np.ndarray, b: np.ndarray, lower: float = 0.0,
                         upper: float = math.inf) -> float:
    """The κ1 [N m] minimising the peak-to-peak motor power, exactly (M15).

    Linear programme in (κ1, u, l): minimise u − l subject to l ≤ A_t + κ1 B_t ≤ u for every
    sample t and lower ≤ κ1 ≤ upper.
    """
    from scipy.optimize import linprog  # here, as in aes_stiffness_max

    a1, b1 = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    n = a1.size
    ones = np.ones(n)
    a_ub = np.vstack([np.column_stack([b1, -ones, 0 * ones]), np.column_stack([-b1, 0 * ones, ones])])
    b_ub = np.concatenate([-a1, a1])
    res = linprog(c=[0.0, 1.0, -1.0], A_ub=a_ub, b_ub=b_ub,
                  bounds=[(lower, None if math.isinf(upper) else upper), (None, None), (None, None)],
                  method="highs")
    if not res.success:
        raise RuntimeError(f"peak-to-peak LP failed: {res.message}")
    return float(res.x[0])


@dataclass(frozen=True)
class StockChoice:
    """The best spring-steel stock for the AES (M19).

    Attributes
    ----------
    thickness : stock thickness [m], or NaN when no stock step lies within the bounds
    stiffness : its κ1 [N m]
    objective : the objective there (variance [W²] or peak-to-peak [W])
    """

    thickness: float
    stiffness: float
    objective: float


def stock_thickness(params: FishParams, optimum: float, lower: float, upper: float,
                    objective: Any) -> StockChoice:
    """Best stock thickness: the better of the two stock neighbours of the continuous optimum (M19).

    The objective is convex in κ1 and κ1 grows with d, so the best stock within the bounds is one
    of the two stock thicknesses around the optimum's thickness (or the stock nearest the
    bounds from inside when a neighbour falls outside them).
    ``objective`` maps κ1 [N m] to the objective value.
    """
    step = params.spine.stock_thickness_step
    d_opt = aes_thickness(params, max(optimum, 0.0)) / step
    candidates = {math.floor(d_opt + 1e-9), math.ceil(d_opt - 1e-9)}
    d_lo = aes_thickness(params, max(lower, 0.0)) / step
    d_hi = aes_thickness(params, upper) / step if math.isfinite(upper) else 1e12
    inside = [n for n in candidates if n >= 1 and d_lo - 1e-9 <= n <= d_hi + 1e-9]
    if not inside:
        # Neighbours outside the bounds: take the stock nearest to the optimum inside them.
        first, last = math.ceil(d_lo - 1e-9), math.floor(d_hi + 1e-9)
        inside = [n for n in (first, last) if n >= 1 and first <= last]
    if not inside:
        return StockChoice(math.nan, math.nan, math.nan)
    scored = [(float(objective(aes_stiffness(params, n * step))), n) for n in sorted(set(inside))]
    value, n = min(scored)
    return StockChoice(n * step, float(aes_stiffness(params, n * step)), value)
