"""Calibration: weighted least squares of chosen parameters against targets and recordings.

Free parameters are dotted names of the parameter file (``fin_link.mass``), each with bounds and
optionally a log scale. The optimiser (scipy ``least_squares``, trust-region reflective,
bounded) works on u ∈ [0, 1] per parameter, x = lo + u (hi − lo) or lo (hi/lo)^u. Residuals are
the targets' w·ln(model/target) (:mod:`targets`) followed by the recordings' relative harmonic
errors (:mod:`observations`); cost = ½ Σ r². The Jacobian is by forward differences, each
column warm-started from the base point's steady states, optionally on several processes.

Uncertainty: cov = s² (JᵀJ)⁺ with s² = 2 cost/(m − n) (the residual scatter; 1 if m ≤ n),
propagated to each parameter's unit. A parameter is *not identifiable* if it ends at a bound,
if its relative sensitivity ‖∂r/∂ln x‖ is below 1e-3 of the largest, if it carries weight in a
near-null direction of the scaled Jacobian (singular value below 1e-3 of the largest), or if
its 1σ uncertainty exceeds its value (the data do not pin it down).

Parameters for which the model has no steady state (a trial step into an unstable fin) get a
penalty residual, so the optimiser rejects the step instead of the start failing.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from fish_twin.calibration.observations import HarmonicObservation, observation_residuals
from fish_twin.calibration.targets import Evaluation, TargetSet, evaluate
from fish_twin.model.errors import CalibrationError, FishTwinError
from fish_twin.model.params import FishParams, params_to_mapping

__all__ = ["DEFAULT_MAX_STEPS", "DEFAULT_TOLERANCE", "CalibrationData", "CalibrationResult", "FreeParameter",
           "calibrate", "parse_free"]

_AT_BOUND = 1e-3
_SENSITIVITY = 1e-3
_NULL_SPACE = 1e-3
_NULL_WEIGHT = 0.3
_DIFF_STEP = 1e-6
_UNCERTAIN = 1.0
_PENALTY = 10.0
DEFAULT_TOLERANCE = 1e-5
"""least_squares ftol = xtol = gtol: stop when a step changes the cost by less than this fraction."""
DEFAULT_MAX_STEPS = 100
"""Optimiser steps (function evaluations of ``least_squares``) per start; each also costs a Jacobian."""
_RESAMPLE = 10


@dataclass(frozen=True)
class FreeParameter:
    """A fitted parameter: dotted name, bounds in its unit, log scale or linear."""

    name: str
    lower: float
    upper: float
    log: bool = False

    def value(self, u: Any) -> Any:
        """Physical value at the optimiser's coordinate u ∈ [0, 1]."""
        if self.log:
            return self.lower * (self.upper / self.lower) ** np.asarray(u)
        return self.lower + np.asarray(u) * (self.upper - self.lower)

    def coordinate(self, x: float) -> float:
        """u ∈ [0, 1] of the physical value ``x`` (clipped into the bounds)."""
        x = min(max(x, self.lower), self.upper)
        if self.log:
            return math.log(x / self.lower) / math.log(self.upper / self.lower)
        return (x - self.lower) / (self.upper - self.lower)

    def derivative(self, u: float) -> float:
        """dx/du at u."""
        return float(self.value(u)) * math.log(self.upper / self.lower) if self.log else self.upper - self.lower

    def spec(self) -> str:
        """The free parameter as written on the command line (``path[:low:high]``)."""
        return f"{self.name}={self.lower:g}:{self.upper:g}{':log' if self.log else ''}"


def _current(params: FishParams, name: str) -> float:
    data = params_to_mapping(params)
    section, _, key = name.partition(".")
    if section not in data or section == "provenance" or key not in data[section]:
        raise CalibrationError(f"free parameter {name!r}: unknown parameter (use section.key of the parameter file)")
    value = data[section][key]
    if isinstance(value, bool) or not isinstance(value, float):
        raise CalibrationError(f"free parameter {name!r}: not a continuous parameter ({value!r})")
    return float(value)


def parse_free(specs: Sequence[str], params: FishParams) -> list[FreeParameter]:
    """Parse ``section.key=LO:HI[:log]`` specs; raises :class:`CalibrationError` with the reason."""
    out: list[FreeParameter] = []
    for spec in specs:
        name, sep, bounds = spec.partition("=")
        name = name.strip()
        if not sep:
            raise CalibrationError(f"free parameter {spec!r}: expected section.key=LO:HI[:log]")
        _current(params, name)
        parts = [p.strip() for p in bounds.split(":")]
        log = len(parts) == 3 and parts[2] == "log"
        if len(parts) not in (2, 3) or (len(parts) == 3 and not log):
            raise CalibrationError(f"free parameter {spec!r}: bounds must be LO:HI or LO:HI:log")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise CalibrationError(
                f"free parameter {spec!r}: bounds {parts[0]!r}, {parts[1]!r} are not numbers") from None
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise CalibrationError(f"free parameter {spec!r}: bounds must be finite")
        if not lo < hi:
            raise CalibrationError(f"free parameter {spec!r}: inverted or empty bounds (lower {lo:g} >= upper {hi:g})")
        if log and lo <= 0:
            raise CalibrationError(f"free parameter {spec!r}: a log scale needs a lower bound > 0")
        if any(p.name == name for p in out):
            raise CalibrationError(f"free parameter {name!r} given twice")
        try:
            params.replace(**{name: lo})
            params.replace(**{name: hi})
        except FishTwinError as exc:
            raise CalibrationError(f"free parameter {spec!r}: a bound is not a valid value: {exc}") from None
        out.append(FreeParameter(name, lo, hi, log))
    if not out:
        raise CalibrationError("no free parameters given")
    return out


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
class ParameterReport:
    """Fitted value, start, 1-σ uncertainty and identifiability of one free parameter."""

    name: str
    start: float
    value: float
    sigma: float
    sensitivity: float
    identifiable: bool
    reasons: tuple[str, ...]

    @property
    def relative_sigma(self) -> float:
        return self.sigma / abs(self.value) if self.value else math.inf


@dataclass(frozen=True)
class CalibrationResult:
    """A calibration's outcome: fitted values, costs before and after, uncertainty and identifiability."""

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


def _apply(params: FishParams, free: Sequence[FreeParameter], u: np.ndarray) -> FishParams:
    return params.replace(**{p.name: float(p.value(ui)) for p, ui in zip(free, u, strict=True)})


class _Problem:
    """The residual function of u, picklable so Jacobian columns can run in worker processes."""

    def __init__(self, params: FishParams, free: Sequence[FreeParameter], data: CalibrationData) -> None:
        self.params, self.free, self.data = params, tuple(free), data

    def __call__(self, u: np.ndarray, warm: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        r, solved, _ = self.data.residuals(_apply(self.params, self.free, u), warm)
        return r, solved


def _column(problem: _Problem, u: np.ndarray, j: int, r0: np.ndarray, warm: dict[str, Any]) -> np.ndarray:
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


class _Objective:
    """Caches the last evaluation so ``least_squares``'s fun and jac share it."""

    def __init__(self, problem: _Problem, pool: Executor | None,
                 progress: Callable[[str], None] | None = None) -> None:
        self.problem, self.pool, self.progress = problem, pool, progress
        self.best = math.inf
        self.u: np.ndarray | None = None
        self.r = np.zeros(0)
        self.warm: dict[str, Any] = {}
        self.evaluations = 0
        self.failures = 0

    def fun(self, u: np.ndarray) -> np.ndarray:
        if self.u is None or not np.array_equal(u, self.u):
            self.evaluations += 1
            try:
                self.r, self.warm = self.problem(u, self.warm or None)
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

    def jac(self, u: np.ndarray) -> np.ndarray:
        r0 = self.fun(u)
        n = u.size
        if self.pool is not None:
            futures = [self.pool.submit(_column, self.problem, u, j, r0, self.warm) for j in range(n)]
            cols = [f.result() for f in futures]
        else:
            cols = [_column(self.problem, u, j, r0, self.warm) for j in range(n)]
        self.evaluations += n
        return np.stack(cols, axis=1)


def _exit_with_parent(parent: int) -> None:
    """Worker initializer: leave when the calibrating process is gone (killed, Ctrl-C)."""
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _starts(free: Sequence[FreeParameter], u0: np.ndarray, count: int, seed: int) -> list[np.ndarray]:
    """The given start, then a Latin-hypercube spread over [0.1, 0.9] per parameter."""
    out = [u0]
    if count > 1:
        rng = np.random.default_rng(seed)
        m = count - 1
        grid = np.stack([rng.permutation(m) for _ in free], axis=1)
        out.extend(list(0.1 + 0.8 * (grid + rng.random(grid.shape)) / m))
    return out


def _identifiability(free: Sequence[FreeParameter], u: np.ndarray, jac_u: np.ndarray, cost: float, m: int
                     ) -> tuple[list[ParameterReport], np.ndarray]:
    n = len(free)
    dxdu = np.array([p.derivative(ui) for p, ui in zip(free, u, strict=True)])
    x = np.array([float(p.value(ui)) for p, ui in zip(free, u, strict=True)])
    jac_x = jac_u / dxdu[None, :]
    jac_ln = jac_x * x[None, :]                    # ∂r/∂ln x
    sens = np.linalg.norm(jac_ln, axis=0)
    s2 = 2.0 * cost / (m - n) if m > n else 1.0
    cov = s2 * np.linalg.pinv(jac_x.T @ jac_x)
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    scaled = jac_ln / np.where(sens > 0, sens, 1.0)[None, :]
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    reports: list[ParameterReport] = []
    for i, p in enumerate(free):
        reasons: list[str] = []
        if u[i] < _AT_BOUND or u[i] > 1.0 - _AT_BOUND:
            reasons.append("at lower bound" if u[i] < 0.5 else "at upper bound")
        if sens[i] < _SENSITIVITY * max(float(sens.max()), 1e-300):
            reasons.append("negligible sensitivity")
        if sigma[i] > _UNCERTAIN * abs(x[i]):
            reasons.append(f"1σ = {sigma[i] / abs(x[i]):.2g}× the value")
        for k, s in enumerate(sv):
            if s < _NULL_SPACE * sv[0] and abs(vt[k, i]) > _NULL_WEIGHT:
                partners = [free[j].name for j in range(n) if j != i and abs(vt[k, j]) > _NULL_WEIGHT]
                reasons.append("correlated" + (f" with {', '.join(partners)}" if partners else "")
                               + f" (singular value {s / sv[0]:.1e} of the largest)")
        reports.append(ParameterReport(p.name, math.nan, float(x[i]), float(sigma[i]), float(sens[i]),
                                       not reasons, tuple(reasons)))
    return reports, sv


def calibrate(params: FishParams, free: Sequence[FreeParameter], data: CalibrationData, *,
              starts: int = 1, seed: int = 0, jobs: int = 1, max_nfev: int = DEFAULT_MAX_STEPS,
              tolerance: float = DEFAULT_TOLERANCE, progress: Callable[[str], None] | None = None) -> CalibrationResult:
    """Fit ``free`` parameters of ``params`` to ``data``; the best of ``starts`` starts wins.

    The first start is the parameters' current values (clipped into the bounds); the others
    spread over the bounds. ``jobs`` > 1 computes Jacobian columns in that many processes.
    """
    t0 = time.perf_counter()
    problem = _Problem(params, free, data)
    u0 = np.array([p.coordinate(_current(params, p.name)) for p in free])
    r_start, _, ev_start = data.residuals(_apply(params, free, u0))
    cost_start = 0.5 * float(r_start @ r_start)
    pool: Executor | None = None
    if jobs > 1:
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("fork" if os.name == "posix" else "spawn"),
                                   initializer=_exit_with_parent, initargs=(os.getpid(),))
    runs: list[dict[str, Any]] = []
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    evaluations = 1
    try:
        rng = np.random.default_rng(seed + 1)
        for k, u_start in enumerate(_starts(free, u0, max(1, starts), seed)):
            obj = _Objective(problem, pool, progress)
            for _ in range(_RESAMPLE if k else 0):
                try:                    # a spread start without a steady state: draw another one
                    obj.fun(u_start)
                    break
                except FishTwinError:
                    u_start = 0.1 + 0.8 * rng.random(len(free))
                    obj = _Objective(problem, pool, progress)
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
                best = (cost, u_fit, obj.jac(u_fit))
                evaluations += len(free)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    if best is None:
        raise CalibrationError("every start failed: " + "; ".join(r["status"] for r in runs))
    cost, u_fit, jac_u = best
    fitted = _apply(params, free, u_fit)
    r_fit, _, ev_fit = data.residuals(fitted)
    reports, sv = _identifiability(free, u_fit, jac_u, cost, r_fit.size)
    reports = [ParameterReport(r.name, float(p.value(u0i)), r.value, r.sigma, r.sensitivity, r.identifiable,
                               r.reasons) for r, p, u0i in zip(reports, free, u0, strict=True)]
    return CalibrationResult(
        params=fitted, start_params=_apply(params, free, u0), free=tuple(free), parameters=tuple(reports),
        cost_start=cost_start, cost=0.5 * float(r_fit @ r_fit), residual_start=r_start, residual=r_fit,
        labels=tuple(data.labels()), evaluation_start=ev_start, evaluation=ev_fit, starts=tuple(runs),
        evaluations=evaluations, wall_s=time.perf_counter() - t0, singular_values=sv)
