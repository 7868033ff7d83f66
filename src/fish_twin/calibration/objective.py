"""The objective a calibration minimises, and what the fit says of each parameter.

:class:`Objective` stacks the data residuals of a :class:`ResidualProblem` (those in a mask)
and a prior's residuals (MAP), with a forward-difference Jacobian whose columns can run in
worker processes, each warm-started from the base point's steady states. A trial point without
a steady state gets a penalty residual, so the optimiser rejects the step.

:func:`identifiability` turns the Jacobian at the fit into the per-parameter report: cov =
s² (JᵀJ + P)⁻¹ (P the prior's precision, 0 without; pseudo-inverse then), s² = 2 cost/(m − n_eff)
with n_eff the trace of the resolution matrix (JᵀJ + P)⁻¹JᵀJ, whose diagonal is each parameter's
*data share*. A parameter is *not identifiable* if it ends at a bound, if its relative
sensitivity ‖∂r/∂ln x‖ is below 1e-3 of the largest, if it carries weight in a near-null direction
of the scaled Jacobian (singular value below 1e-3 of the largest), or if its 1σ exceeds its value.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from fish_twin.calibration.free import FreeParameter
from fish_twin.calibration.prior import Prior
from fish_twin.calibration.subspace import Subspace
from fish_twin.model.errors import CalibrationError, FishTwinError

__all__ = ["FitOutcome", "Objective", "ParameterReport", "ResidualProblem", "identifiability", "jacobian_column"]

_AT_BOUND = 1e-3
_SENSITIVITY = 1e-3
_NULL_SPACE = 1e-3
_NULL_WEIGHT = 0.3
_DIFF_STEP = 1e-6
_UNCERTAIN = 1.0
_PENALTY = 10.0

@dataclass(frozen=True)
class ParameterReport:
    """Fitted value, start, 1-σ uncertainty and identifiability of one free parameter.

    ``sigma`` is the posterior 1σ (data and prior); ``identifiable`` is the data's verdict alone;
    ``data_share`` ∈ [0, 1] is the diagonal of the resolution matrix (JᵀJ + P)⁻¹JᵀJ in the fitting
    scale: 1 = set by the data, 0 = kept at its prior. ``kept_at_prior``: a prior applies and the
    data's share is below ½.
    """

    name: str
    start: float
    value: float
    sigma: float
    sensitivity: float
    identifiable: bool
    reasons: tuple[str, ...]
    data_share: float = 1.0
    kept_at_prior: bool = False

    @property
    def relative_sigma(self) -> float:
        """1σ / |value| (inf at 0)."""
        return self.sigma / abs(self.value) if self.value else math.inf



class ResidualProblem(Protocol):
    """What :func:`fit_problem` fits: the data residuals as a function of u ∈ [0, 1]ⁿ (picklable).

    ``warm`` is what the previous call returned (a start for nearby parameters) or None.
    Raises :class:`FishTwinError` where the model has no answer (e.g. no steady state).
    """

    free: tuple[FreeParameter, ...]

    def __call__(self, u: np.ndarray, warm: dict[str, Any] | None = None
                 ) -> tuple[np.ndarray, dict[str, Any]]:
        """Every data residual at u, and a warm start for the next call."""
        ...



def jacobian_column(problem: ResidualProblem, u: np.ndarray, j: int, r0: np.ndarray,
                    warm: dict[str, Any]) -> np.ndarray:
    """∂r/∂u_j by a forward difference (backward at the upper bound or where forward fails)."""
    first = _DIFF_STEP if u[j] + _DIFF_STEP <= 1.0 else -_DIFF_STEP
    for du in (first, -first):
        v = u.copy()
        v[j] += du
        try:
            r, _ = problem(v, warm)
        except FishTwinError:
            continue
        return np.asarray((r - r0) / du, dtype=float)
    raise CalibrationError(f"no steady state on either side of the current point along {problem.free[j].name}")


class Objective:
    """Data residuals (those in ``mask``) then prior residuals.

    Caches the last evaluation so ``least_squares``'s fun and jac share it.
    """

    def __init__(self, problem: ResidualProblem, pool: Executor | None, mask: np.ndarray | None,
                 prior: Prior | None, progress: Callable[[str], None] | None = None) -> None:
        self.problem, self.pool, self.progress = problem, pool, progress
        self.mask, self.prior = mask, prior
        self.best = math.inf
        self.u: np.ndarray | None = None
        self.r_data = np.zeros(0)
        self.r = np.zeros(0)
        self.warm: dict[str, Any] = {}
        self.evaluations = 0
        self.failures = 0

    def _select(self, r: np.ndarray) -> np.ndarray:
        return r if self.mask is None else r[self.mask]

    def _prior(self, u: np.ndarray) -> np.ndarray:
        return np.zeros(0) if self.prior is None else self.prior.residuals(u)

    def fun(self, u: np.ndarray) -> np.ndarray:
        """Masked data residuals then prior residuals at u (cached; a penalty where no steady state)."""
        if self.u is None or not np.array_equal(u, self.u):
            self.evaluations += 1
            try:
                self.r_data, self.warm = self.problem(u, self.warm or None)
                self.r = np.concatenate([self._select(self.r_data), self._prior(u)])
            except FishTwinError:
                if self.u is None:
                    raise               # the start itself has no steady state
                self.r = np.full(self.r.size, _PENALTY)
                self.failures += 1
            self.u = u.copy()
            cost = 0.5 * float(self.r @ self.r)
            if cost < self.best:
                self.best = cost
                if self.progress is not None:
                    self.progress(f"  evaluation {self.evaluations}: cost {cost:.6g}")
        return self.r

    def data_jac(self, u: np.ndarray) -> np.ndarray:
        """∂(all data residuals)/∂u at u (held-out ones included)."""
        self.fun(u)
        r0 = self.r_data
        n = u.size
        if self.pool is not None:
            futures = [self.pool.submit(jacobian_column, self.problem, u, j, r0, self.warm) for j in range(n)]
            cols = [f.result() for f in futures]
        else:
            cols = [jacobian_column(self.problem, u, j, r0, self.warm) for j in range(n)]
        self.evaluations += n
        return np.stack(cols, axis=1)

    def jac(self, u: np.ndarray) -> np.ndarray:
        """∂(fun)/∂u: the masked data Jacobian over the prior's."""
        jd = self.data_jac(u)
        jp = np.zeros((0, u.size)) if self.prior is None else self.prior.jacobian(u)
        return np.vstack([self._select(jd), jp])



def identifiability(free: Sequence[FreeParameter], u: np.ndarray, jac_u: np.ndarray, cost: float, m: int,
                     prior: Prior | None) -> tuple[list[ParameterReport], np.ndarray, np.ndarray]:
    """Per-parameter reports, the scaled Jacobian's singular values, the posterior covariance (scale g).

    ``jac_u``: the fitted data residuals' Jacobian in u; ``cost`` their ½Σr².
    """
    n = len(free)
    x = np.array([float(p.value(ui)) for p, ui in zip(free, u, strict=True)])
    jac_g = jac_u / np.array([p.scale_derivative() for p in free])[None, :]   # ∂r/∂g, g = ln x or x
    dxdg = np.array([xi if p.log else 1.0 for p, xi in zip(free, x, strict=True)])
    jac_x = jac_g / dxdg[None, :]
    jac_ln = jac_x * x[None, :]                    # ∂r/∂ln x
    sens = np.linalg.norm(jac_ln, axis=0)
    info = jac_g.T @ jac_g
    precision = np.zeros((n, n)) if prior is None else prior.precision_scaled()
    if np.any(precision):
        post = np.linalg.inv(info + precision)
        share = np.clip(np.diag(post @ info), 0.0, 1.0)
    else:
        post = np.linalg.pinv(info)
        share = np.clip(np.diag(post @ info), 0.0, 1.0)
    # inv/pinv of an ill-conditioned matrix is symmetric only to rounding (1e-14 off for a 1e-4
    # singular value ratio), and a written file's covariance must be exactly symmetric to load.
    post = 0.5 * (post + post.T)
    n_eff = float(share.sum())
    s2 = 2.0 * cost / (m - n_eff) if m > n_eff + 0.5 else 1.0
    cov_g = s2 * post
    sigma = np.sqrt(np.clip(np.diag(cov_g), 0.0, None)) * dxdg
    sigma_data = np.sqrt(np.clip(np.diag(s2 * np.linalg.pinv(info)), 0.0, None)) * dxdg
    scaled = jac_ln / np.where(sens > 0, sens, 1.0)[None, :]
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    regularised = prior is not None and prior.strength > 0
    reports: list[ParameterReport] = []
    for i, p in enumerate(free):
        reasons: list[str] = []
        if u[i] < _AT_BOUND or u[i] > 1.0 - _AT_BOUND:
            reasons.append("at lower bound" if u[i] < 0.5 else "at upper bound")
        if sens[i] < _SENSITIVITY * max(float(sens.max()), 1e-300):
            reasons.append("negligible sensitivity")
        if sigma_data[i] > _UNCERTAIN * abs(x[i]):
            reasons.append(f"1σ = {sigma_data[i] / abs(x[i]):.2g}× the value")
        for k, s in enumerate(sv):
            if s < _NULL_SPACE * sv[0] and abs(vt[k, i]) > _NULL_WEIGHT:
                partners = [free[j].name for j in range(n) if j != i and abs(vt[k, j]) > _NULL_WEIGHT]
                reasons.append("correlated" + (f" with {', '.join(partners)}" if partners else "")
                               + f" (singular value {s / sv[0]:.1e} of the largest)")
        reports.append(ParameterReport(p.name, math.nan, float(x[i]), float(sigma[i]), float(sens[i]),
                                       not reasons, tuple(reasons), float(share[i]),
                                       regularised and share[i] < 0.5))
    return reports, sv, cov_g


@dataclass(frozen=True)
class FitOutcome:
    """The best start's fit of a :class:`ResidualProblem`."""

    u: np.ndarray
    cost: float
    """½Σr² of the fitted data residuals (mask) at u."""
    prior_cost: float
    residual: np.ndarray
    """Every data residual at u (held-out ones included)."""
    parameters: tuple[ParameterReport, ...]
    singular_values: np.ndarray
    covariance: np.ndarray
    starts: tuple[dict[str, Any], ...]
    evaluations: int
    subspace: Subspace | None = None
    """The fitted directions (``directions`` = K), None for a fit of every parameter."""
