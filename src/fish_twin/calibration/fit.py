"""Calibration: weighted least squares of chosen parameters against targets and recordings.

Free parameters are dotted names of the parameter file (``fin_link.mass``), each with bounds and
optionally a log scale. The optimiser (scipy ``least_squares``, trust-region reflective,
bounded) works on u ∈ [0, 1] per parameter, x = lo + u (hi − lo) or lo (hi/lo)^u. Residuals are
the targets' w·ln(model/target) (:mod:`targets`) followed by the recordings' relative harmonic
errors (:mod:`observations`); cost = ½ Σ r². The Jacobian is by forward differences, each
column warm-started from the base point's steady states, optionally on several processes.

Each fit reports every parameter's 1σ, identifiability and data share (:mod:`objective`).

Priors (:mod:`prior`) append √λ (g(x) − g(c))/w per parameter (MAP fitting), and ``mask``
fits a subset of the data residuals (cross-validation, :mod:`cv`); λ = ∞ keeps the start. Each
parameter's *data share* is the diagonal of the resolution matrix (JᵀJ + P)⁻¹JᵀJ in the fitting
scale (g = ln x or x): below ½ with a prior, the parameter is reported *kept at its prior*.

``directions`` = K fits only the K leading directions of the whitened Jacobian at the start
(:mod:`subspace`) and keeps the rest there; each parameter's data share is then its weight in
the fitted subspace.

Parameters for which the model has no steady state (a trial step into an unstable fin) get a
penalty residual, so the optimiser rejects the step instead of the start failing.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

import numpy as np

from fish_twin.calibration.free import FreeParameter, current_value, parse_free
from fish_twin.calibration.objective import FitOutcome, Objective, ParameterReport, ResidualProblem, identifiability
from fish_twin.calibration.observations import HarmonicObservation, observation_residuals
from fish_twin.calibration.prior import Prior
from fish_twin.calibration.subspace import Subspace
from fish_twin.calibration.subspace_fit import fit_subspace
from fish_twin.calibration.targets import Evaluation, TargetSet, evaluate
from fish_twin.model.errors import CalibrationError, FishTwinError
from fish_twin.model.params import FishParams

__all__ = [
    "DEFAULT_MAX_STEPS",
    "DEFAULT_TOLERANCE",
    "CalibrationData",
    "CalibrationResult",
    "FishProblem",
    "FitOutcome",
    "FreeParameter",
    "ParameterReport",
    "ResidualProblem",
    "calibrate",
    "fit_problem",
    "parse_free",
]

DEFAULT_TOLERANCE = 1e-5
"""least_squares ftol = xtol = gtol: stop when a step changes the cost by less than this fraction."""
DEFAULT_MAX_STEPS = 100
"""Optimiser steps (function evaluations of ``least_squares``) per start; each also costs a Jacobian."""
_RESAMPLE = 10


@dataclass(frozen=True)
class CalibrationData:
    """What the fit compares with: a targets file and/or recordings (harmonic observations)."""

    targets: TargetSet | None = None
    observations: tuple[HarmonicObservation, ...] = ()

    def residuals(self, params: FishParams, warm: dict[str, Any] | None = None
                  ) -> tuple[np.ndarray, dict[str, Any], Evaluation | None]:
        """Residual vector, the steady states found (warm start), and the targets' evaluation."""
        warm = warm or {}
        parts: list[np.ndarray] = []
        solved: dict[str, Any] = {}
        ev = None
        if self.targets is not None:
            ev = evaluate(params, self.targets, warm_start=warm.get("targets"))
            parts.append(ev.residual)
            solved["targets"] = ev.warm_start
        if self.observations:
            r, solved["observations"] = observation_residuals(params, self.observations, warm.get("observations"))
            parts.append(r)
        if not parts:
            raise CalibrationError("nothing to calibrate against: give targets and/or bags")
        return np.concatenate(parts), solved, ev

    def labels(self) -> list[str]:
        """One label per residual, in order."""
        out = [t.id for t in self.targets.items] if self.targets is not None else []
        for o in self.observations:
            out.extend(o.labels())
        return out


@dataclass(frozen=True)
class CalibrationResult:
    """A calibration's outcome: fitted values, costs before and after, uncertainty and identifiability.

    ``cost`` is the data's ½Σr² over the fitted residuals (``mask``), ``prior_cost`` the prior's;
    ``residual`` covers every data residual, held-out ones included. ``covariance`` is the
    posterior covariance in the fitting scale (ln x for log parameters, x otherwise).
    """

    params: FishParams
    start_params: FishParams
    free: tuple[FreeParameter, ...]
    parameters: tuple[ParameterReport, ...]
    cost_start: float
    cost: float
    residual_start: np.ndarray
    residual: np.ndarray
    labels: tuple[str, ...]
    evaluation_start: Evaluation | None
    evaluation: Evaluation | None
    starts: tuple[dict[str, Any], ...]
    evaluations: int
    wall_s: float
    singular_values: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    prior: Prior | None = None
    prior_cost: float = 0.0
    covariance: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    cross_validation: Any = None
    """A :class:`fish_twin.calibration.cv.CrossValidation` when the fit was cross-validated."""
    subspace: Subspace | None = None
    """The fitted directions when only some were fitted (``directions``), else None."""


def _apply(params: FishParams, free: Sequence[FreeParameter], u: np.ndarray) -> FishParams:
    return params.replace(**{p.name: float(p.value(ui)) for p, ui in zip(free, u, strict=True)})


class FishProblem:
    """The fish model's residuals of u, picklable so Jacobian columns can run in worker processes."""

    def __init__(self, params: FishParams, free: Sequence[FreeParameter], data: CalibrationData) -> None:
        self.params, self.free, self.data = params, tuple(free), data

    def __call__(self, u: np.ndarray, warm: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Targets' then recordings' residuals at u, and the steady states found."""
        r, solved, _ = self.data.residuals(_apply(self.params, self.free, u), warm)
        return r, solved


def _exit_with_parent(parent: int) -> None:
    """Worker initializer: leave when the calibrating process is gone (killed, Ctrl-C)."""
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def worker_pool(jobs: int) -> Executor | None:
    """``jobs`` forked worker processes that leave with this one (None for jobs ≤ 1)."""
    if jobs <= 1:
        return None
    return ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("fork" if os.name == "posix" else "spawn"),
                               initializer=_exit_with_parent, initargs=(os.getpid(),))


def _starts(free: Sequence[FreeParameter], u0: np.ndarray, count: int, seed: int) -> list[np.ndarray]:
    """The given start, then a Latin-hypercube spread over [0.1, 0.9] per parameter."""
    out = [u0]
    if count > 1:
        rng = np.random.default_rng(seed)
        m = count - 1
        grid = np.stack([rng.permutation(m) for _ in free], axis=1)
        out.extend(list(0.1 + 0.8 * (grid + rng.random(grid.shape)) / m))
    return out


def fit_problem(problem: ResidualProblem, u0: np.ndarray, *, mask: np.ndarray | None = None,
                prior: Prior | None = None, starts: int = 1, seed: int = 0, pool: Executor | None = None,
                max_nfev: int = DEFAULT_MAX_STEPS, tolerance: float = DEFAULT_TOLERANCE,
                progress: Callable[[str], None] | None = None, directions: int | None = None) -> FitOutcome:
    """Bounded least squares of ``problem``'s residuals in ``mask`` (all if None) plus ``prior``'s.

    The first start is ``u0``; the others spread over the bounds; the lowest total cost wins.
    ``directions`` = K < n fits only K directions from ``u0`` (:mod:`subspace`; one start).
    """
    free = problem.free
    if prior is not None and prior.keeps_start:
        return _at_start(problem, u0, mask, prior, pool)
    if directions is not None and directions < len(free):
        return fit_subspace(problem, u0, directions, mask=mask, prior=prior, pool=pool, max_nfev=max_nfev,
                             tolerance=tolerance, progress=progress)
    runs: list[dict[str, Any]] = []
    best: tuple[float, np.ndarray, Objective] | None = None
    evaluations = 0
    rng = np.random.default_rng(seed + 1)
    for k, u_start in enumerate(_starts(free, u0, max(1, starts), seed)):
        obj = Objective(problem, pool, mask, prior, progress)
        for _ in range(_RESAMPLE if k else 0):
            try:                    # a spread start without a steady state: draw another one
                obj.fun(u_start)
                break
            except FishTwinError:
                u_start = 0.1 + 0.8 * rng.random(len(free))
                obj = Objective(problem, pool, mask, prior, progress)
        from scipy.optimize import least_squares  # here: at module level its import (1.1 s) delays every CLI command

        try:
            sol = least_squares(obj.fun, u_start, jac=obj.jac, bounds=(0.0, 1.0), method="trf",
                                x_scale=1.0, ftol=tolerance, xtol=tolerance, gtol=tolerance,
                                max_nfev=max_nfev)
            cost, u_fit, status = float(sol.cost), np.asarray(sol.x), sol.message
        except (ValueError, ArithmeticError, FishTwinError) as exc:
            cost, u_fit, status = math.inf, u_start, f"failed: {exc}"
        evaluations += obj.evaluations
        runs.append({"start": k, "cost": cost, "evaluations": obj.evaluations, "status": str(status),
                     "rejected_without_steady_state": obj.failures,
                     "values": {p.name: float(p.value(ui)) for p, ui in zip(free, u_fit, strict=True)}})
        if progress is not None:
            progress(f"start {k + 1}/{max(1, starts)}: cost {cost:.6g} after {obj.evaluations} evaluations")
        if math.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, u_fit, obj)
    if best is None:
        raise CalibrationError("every start failed: " + "; ".join(r["status"] for r in runs))
    _, u_fit, obj = best
    jac_all = obj.data_jac(u_fit)              # also evaluates the residuals at u_fit
    evaluations += len(free) + 1
    r_all = obj.r_data
    sel = r_all if mask is None else r_all[mask]
    jac_fit = jac_all if mask is None else jac_all[mask]
    cost = 0.5 * float(sel @ sel)
    r_prior = np.zeros(0) if prior is None else prior.residuals(u_fit)
    reports, sv, cov = identifiability(free, u_fit, jac_fit, cost, sel.size, prior)
    return FitOutcome(u=u_fit, cost=cost, prior_cost=0.5 * float(r_prior @ r_prior), residual=r_all,
                      parameters=tuple(reports), singular_values=sv, covariance=cov, starts=tuple(runs),
                      evaluations=evaluations)


def _at_start(problem: ResidualProblem, u0: np.ndarray, mask: np.ndarray | None, prior: Prior,
              pool: Executor | None) -> FitOutcome:
    """λ = ∞: no fit. The start's residuals and the data's verdict on each parameter.

    The covariance is the Laplace approximation at the start with the prior's widths as stated and
    the data at their own scatter s²: (JᵀJ/s² + diag(1/w²))⁻¹ in the fitting scale, so the data
    still narrow what they pin down.
    """
    obj = Objective(problem, pool, mask, None)
    jac_all = obj.data_jac(u0)
    r_all = obj.r_data
    sel = r_all if mask is None else r_all[mask]
    cost = 0.5 * float(sel @ sel)
    jac = jac_all if mask is None else jac_all[mask]
    reports, sv, _ = identifiability(problem.free, u0, jac, cost, sel.size, None)
    # Posterior with the prior's widths as stated and the data at their own scatter s².
    jac_g = jac / np.array([p.scale_derivative() for p in problem.free])[None, :]
    info, prec = jac_g.T @ jac_g, np.diag(1.0 / np.array(prior.widths) ** 2)
    s2 = 2.0 * cost / max(sel.size, 1)
    for _ in range(3):
        cov = np.linalg.inv(info / s2 + prec)
        n_eff = float(np.trace(cov @ info) / s2)
        s2 = 2.0 * cost / (sel.size - n_eff) if sel.size > n_eff + 0.5 else 1.0
    cov = np.linalg.inv(info / s2 + prec)
    share = np.clip(np.diag(cov @ info) / s2, 0.0, 1.0)
    sigma = np.sqrt(np.diag(cov))
    kept = tuple(dataclasses.replace(r, sigma=float(sg * (r.value if p.log else 1.0)), data_share=float(sh),
                                     kept_at_prior=True)
                 for r, p, sg, sh in zip(reports, problem.free, sigma, share, strict=True))
    run = {"start": 0, "cost": cost, "evaluations": obj.evaluations, "status": "kept at the start (λ = ∞)",
           "rejected_without_steady_state": 0,
           "values": {p.name: float(p.value(ui)) for p, ui in zip(problem.free, u0, strict=True)}}
    return FitOutcome(u=u0.copy(), cost=cost, prior_cost=0.0, residual=r_all, parameters=kept, singular_values=sv,
                      covariance=cov, starts=(run,), evaluations=obj.evaluations)


def calibrate(params: FishParams, free: Sequence[FreeParameter], data: CalibrationData, *,
              prior: Prior | None = None, mask: np.ndarray | None = None,
              starts: int = 1, seed: int = 0, jobs: int = 1, pool: Executor | None = None,
              max_nfev: int = DEFAULT_MAX_STEPS, tolerance: float = DEFAULT_TOLERANCE,
              progress: Callable[[str], None] | None = None, directions: int | None = None) -> CalibrationResult:
    """Fit ``free`` parameters of ``params`` to ``data`` (MAP with ``prior``); best of ``starts`` wins.

    The first start is the parameters' current values (clipped into the bounds); the others
    spread over the bounds. ``mask`` (boolean over the data residuals) fits a subset, for
    cross-validation. ``jobs`` > 1 computes Jacobian columns in that many processes (or give a
    ``pool``).
    """
    t0 = time.perf_counter()
    problem = FishProblem(params, free, data)
    u0 = np.array([p.coordinate(current_value(params, p.name)) for p in free])
    r_start, _, ev_start = data.residuals(_apply(params, free, u0))
    sel0 = r_start if mask is None else r_start[mask]
    own_pool = worker_pool(jobs) if pool is None else None
    try:
        out = fit_problem(problem, u0, mask=mask, prior=prior, starts=starts, seed=seed,
                          pool=pool or own_pool, max_nfev=max_nfev, tolerance=tolerance, progress=progress,
                          directions=directions)
    finally:
        if own_pool is not None:
            own_pool.shutdown(cancel_futures=True)
    fitted = _apply(params, free, out.u)
    ev_fit = evaluate(fitted, data.targets) if data.targets is not None else None
    reports = tuple(ParameterReport(r.name, float(p.value(u0i)), r.value, r.sigma, r.sensitivity, r.identifiable,
                                    r.reasons, r.data_share, r.kept_at_prior)
                    for r, p, u0i in zip(out.parameters, free, u0, strict=True))
    return CalibrationResult(
        params=fitted, start_params=_apply(params, free, u0), free=tuple(free), parameters=reports,
        cost_start=0.5 * float(sel0 @ sel0), cost=out.cost, residual_start=r_start, residual=out.residual,
        labels=tuple(data.labels()), evaluation_start=ev_start, evaluation=ev_fit, starts=out.starts,
        evaluations=out.evaluations + 1, wall_s=time.perf_counter() - t0, singular_values=out.singular_values,
        prior=prior, prior_cost=out.prior_cost, covariance=out.covariance, subspace=out.subspace)
