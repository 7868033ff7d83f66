"""Cross-validation of a calibration: how well the fitted model predicts what it was not fitted to.

The data are cut into *units*: one per weighted target item and one per recording (bag or bag
time block). Each unit has a *group* (a target item's ``group``, e.g. the κ2 = 0.164 sweep;
a recording's bag), and splits are made of units:

- ``K`` (an integer): K folds of units, assigned round-robin after a permutation drawn from
  ``seed`` (deterministic, disjoint, every unit held out exactly once);
- ``groups``: leave one group out, one fold per group (sorted by name).

λ = ∞ keeps the start (no fit); the start's own error on every unit is always reported as the
baseline a calibration has to beat (it needs no fold: nothing was fitted).

For each prior strength λ (:mod:`prior`), each number of fitted directions K (:mod:`subspace`;
None = every parameter) and fold, the free parameters are fitted to the other folds' units and
the held-out units are predicted. A unit's *error* is its unweighted residual:
ln(model/target) for a target (η_r through 1 − η_r, thrust by magnitude; the fit's residual
divided by its weight), the RMS of the relative harmonic errors for a recording. The CV
prediction error is the RMS of the held-out errors over every unit; the (λ, K) with the lowest
one is chosen, and the final fit uses all data at that (λ, K).

Folds run in worker processes (one fit each); the warm starts are per process.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass
from typing import Any

import numpy as np

from fish_twin.calibration.fit import (
    DEFAULT_MAX_STEPS,
    DEFAULT_TOLERANCE,
    CalibrationData,
    ResidualProblem,
    fit_problem,
    worker_pool,
)
from fish_twin.calibration.prior import Prior
from fish_twin.model.errors import CalibrationError

__all__ = ["CrossValidation", "Fold", "StrengthScore", "Unit", "cross_validate", "data_units", "make_splits",
           "parse_cv"]


@dataclass(frozen=True)
class Unit:
    """What one fold holds out together: residual positions, and 1/weight to unweight them."""

    label: str
    group: str
    index: tuple[int, ...]
    unweight: tuple[float, ...]

    def error(self, residual: np.ndarray) -> float:
        """The unit's unweighted error: the signed residual for one item, the RMS for several."""
        r = residual[list(self.index)] * np.array(self.unweight)
        return float(r[0]) if r.size == 1 else float(np.sqrt(np.mean(r * r)))


@dataclass(frozen=True)
class Fold:
    """One split: its name and the units it holds out (indices into the unit list)."""

    name: str
    held_out: tuple[int, ...]


def data_units(data: CalibrationData) -> list[Unit]:
    """The cross-validation units of ``data``: weighted target items, then recordings."""
    units: list[Unit] = []
    pos = 0
    if data.targets is not None:
        for t in data.targets.items:
            if t.weight > 0:
                units.append(Unit(t.id, t.group, (pos,), (1.0 / t.weight,)))
            pos += 1
    for obs in data.observations:
        n = len(obs.labels())
        per = 2 * obs.harmonics + 1
        unweight = tuple(1.0 / w if (w := obs.weights.get(name, 1.0)) > 0 else 0.0
                         for name in obs.coefficients for _ in range(per))
        units.append(Unit(obs.source, obs.group or obs.source, tuple(range(pos, pos + n)), unweight))
        pos += n
    return units


def parse_cv(raw: str | int) -> int | str:
    """``--cv`` as given: an integer K ≥ 2 or ``groups``; raises :class:`CalibrationError`."""
    if isinstance(raw, int) and not isinstance(raw, bool):
        k = raw
    elif isinstance(raw, str) and raw.strip().lower() == "groups":
        return "groups"
    else:
        try:
            k = int(str(raw).strip())
        except ValueError:
            raise CalibrationError(f"--cv {raw!r}: expected an integer K >= 2 (K folds) or 'groups' "
                                   "(leave one group out)") from None
    if k < 2:
        raise CalibrationError(f"--cv {raw!r}: K must be >= 2 (K folds)")
    return k


def make_splits(units: Sequence[Unit], cv: int | str, seed: int = 0) -> list[Fold]:
    """Deterministic, disjoint folds covering every unit once (see the module doc)."""
    n = len(units)
    if cv == "groups":
        groups = sorted({u.group for u in units})
        if len(groups) < 2:
            raise CalibrationError(f"--cv groups: the data have {len(groups)} group(s); need at least 2")
        return [Fold(g, tuple(i for i, u in enumerate(units) if u.group == g)) for g in groups]
    if not isinstance(cv, int) or isinstance(cv, bool) or cv < 2:
        raise CalibrationError(f"--cv {cv!r}: expected an integer K >= 2 or 'groups'")
    if cv > n:
        raise CalibrationError(f"--cv {cv}: more folds than cross-validation units ({n})")
    order = np.random.default_rng(seed).permutation(n)
    return [Fold(f"fold {k + 1}/{cv}", tuple(sorted(int(i) for i in order[k::cv]))) for k in range(cv)]


def _label(strength: float, directions: int | None) -> str:
    return f"λ={strength:g}" + ("" if directions is None else f" K={directions}")


@dataclass(frozen=True)
class StrengthScore:
    """Cross-validation at one prior strength λ (and number of fitted directions K)."""

    strength: float
    cv_error: float
    """RMS over every unit of its held-out error."""
    train_error: float
    """RMS over folds and training units of the fitted error."""
    validation_cost: tuple[float, ...]
    """Per fold: ½Σr² (weighted) of the held-out residuals."""
    train_cost: tuple[float, ...]
    """Per fold: ½Σr² (weighted) of the fitted data residuals."""
    unit_errors: tuple[float, ...]
    """Per unit: its held-out error (unit order)."""
    evaluations: int
    directions: int | None = None
    """K fitted directions (:mod:`subspace`), None: every free parameter."""

    @property
    def label(self) -> str:
        """``λ=0.3`` or ``λ=0 K=2``."""
        return _label(self.strength, self.directions)

    def versus(self, other: StrengthScore) -> tuple[float, float]:
        """Paired difference of mean squared held-out error against ``other``, and its standard error.

        d_i = e_i² − o_i² over the units (the same units, the same folds): mean(d) < 0 means this
        candidate predicts better. The standard error std(d)/√n treats units as independent; units
        held out by one fit are not quite, so it is a lower bound when folds are large.
        """
        d = np.square(np.asarray(self.unit_errors)) - np.square(np.asarray(other.unit_errors))
        if d.size < 2:
            return float(np.mean(d)) if d.size else math.nan, math.nan
        return float(np.mean(d)), float(np.std(d, ddof=1) / math.sqrt(d.size))

    def group_errors(self, units: Sequence[Unit]) -> dict[str, float]:
        """RMS held-out error per group."""
        out: dict[str, list[float]] = {}
        for u, e in zip(units, self.unit_errors, strict=True):
            out.setdefault(u.group, []).append(e)
        return {g: float(np.sqrt(np.mean(np.square(v)))) for g, v in sorted(out.items())}

    def worst_group(self, units: Sequence[Unit]) -> tuple[str, float]:
        """The group with the highest RMS held-out error, and that error."""
        errors = self.group_errors(units)
        g = max(errors, key=lambda k: errors[k])
        return g, errors[g]


@dataclass(frozen=True)
class CrossValidation:
    """Every strength's scores, the folds and the chosen strength."""

    scheme: str
    units: tuple[Unit, ...]
    folds: tuple[Fold, ...]
    scores: tuple[StrengthScore, ...]
    wall_s: float
    start: StrengthScore | None = None
    """The start itself as the prediction of every unit (no fit, λ = ∞): the baseline to beat."""

    @property
    def best(self) -> StrengthScore:
        """The candidate with the lowest CV error (on a tie the stronger prior, then fewer directions)."""
        return min(self.scores, key=lambda s: (round(s.cv_error, 12), -s.strength,
                                               math.inf if s.directions is None else s.directions))

    def summary(self) -> dict[str, Any]:
        """What the written parameter file records (provenance)."""
        best = self.best
        worst, worst_err = best.worst_group(self.units)
        start = {} if self.start is None else {
            "start_error": round(self.start.cv_error, 6),
            "start_worst_group": "{} ({:.3f})".format(*self.start.worst_group(self.units))}
        subspace = any(s.directions is not None for s in self.scores)
        key = (lambda s: s.label) if subspace else (lambda s: f"{s.strength:g}")
        chosen = {"chosen_directions": best.directions or "all"} if subspace else {}
        return {"scheme": self.scheme, "folds": len(self.folds), "units": len(self.units), **start,
                "strengths": sorted({s.strength for s in self.scores}), "chosen_strength": best.strength, **chosen,
                "cv_error": {key(s): round(s.cv_error, 6) for s in self.scores},
                **({} if self.start is None else {"mse_minus_start": {
                    key(s): [round(v, 6) for v in s.versus(self.start)] for s in self.scores}}),
                "train_error": {key(s): round(s.train_error, 6) for s in self.scores},
                "validation_cost": {key(s): round(sum(s.validation_cost), 6) for s in self.scores},
                "fold_costs": {f.name: {"train": round(t, 6), "validation": round(v, 6)}
                               for f, t, v in zip(self.folds, best.train_cost, best.validation_cost, strict=True)},
                "worst_group": f"{worst} ({worst_err:.3f})",
                "held_out_errors": {u.label: round(e, 6) for u, e in zip(self.units, best.unit_errors,
                                                                          strict=True)}}


def _mask(size: int, units: Sequence[Unit], fold: Fold) -> np.ndarray:
    mask = np.ones(size, dtype=bool)
    for i in fold.held_out:
        mask[list(units[i].index)] = False
    return mask


def _fold_fit(problem: ResidualProblem, u0: np.ndarray, mask: np.ndarray, prior: Prior | None,
              max_nfev: int, tolerance: float, directions: int | None = None) -> tuple[np.ndarray, float, int]:
    """One fold's fit (in a worker): every data residual at the fit, the fitted cost, evaluations."""
    out = fit_problem(problem, u0, mask=mask, prior=prior, max_nfev=max_nfev, tolerance=tolerance,
                      directions=directions)
    return out.residual, out.cost, out.evaluations


def _candidates(strengths: Sequence[float], directions: Sequence[int | None]) -> list[tuple[float, int | None]]:
    """(λ, K) pairs to compare: every strength with every K, except λ = ∞ (no fit) once."""
    out: list[tuple[float, int | None]] = []
    for s in strengths:
        out.extend([(float(s), None)] if math.isinf(s) else [(float(s), d) for d in directions])
    return out


def cross_validate(problem: ResidualProblem, u0: np.ndarray, units: Sequence[Unit], folds: Sequence[Fold],
                   size: int, *, prior: Prior | None, strengths: Sequence[float], jobs: int = 1,
                   pool: Executor | None = None, max_nfev: int = DEFAULT_MAX_STEPS,
                   tolerance: float = DEFAULT_TOLERANCE, scheme: str = "",
                   progress: Callable[[str], None] | None = None,
                   directions: Sequence[int | None] = (None,)) -> CrossValidation:
    """Fit every fold at every (strength, directions) candidate and score the held-out units.

    ``size`` is the length of the problem's data residual vector; ``strengths`` the prior
    strengths λ to compare (only 0 without a prior); ``directions`` the numbers K of fitted
    directions (None: all). Fold fits run on ``pool`` or ``jobs`` processes.
    """
    t0 = time.perf_counter()
    if prior is None and any(s > 0 for s in strengths):
        raise CalibrationError("prior strengths > 0 need a prior (a 'prior:' section or --prior-width)")
    if not strengths:
        raise CalibrationError("no prior strengths to cross-validate")
    if not directions:
        raise CalibrationError("no numbers of directions to cross-validate")
    candidates = _candidates(strengths, directions)
    r0, _ = problem(u0, None)
    owned = worker_pool(jobs) if pool is None else None
    run = pool or owned
    Result = tuple[np.ndarray, float, int]
    jobs_list: list[tuple[int, int, Future[Result] | Result]] = []
    results: dict[tuple[int, int], Result] = {}

    def done(c: int, k: int, result: Result) -> None:
        results[(c, k)] = result
        if progress is not None:
            progress(f"cv {_label(*candidates[c])} {folds[k].name}: fitted cost {result[1]:.6g}")

    try:
        for c, (s, d) in enumerate(candidates):
            p = prior.with_strength(s) if prior is not None and s > 0 else None
            if p is not None and p.keeps_start:       # no fit: every fold predicts with the start
                for k, fold in enumerate(folds):
                    sel = r0[_mask(size, units, fold)]
                    jobs_list.append((c, k, (r0, 0.5 * float(sel @ sel), 0)))
                continue
            for k, fold in enumerate(folds):
                mask = _mask(size, units, fold)
                if run is not None:
                    jobs_list.append((c, k, run.submit(_fold_fit, problem, u0, mask, p, max_nfev, tolerance, d)))
                else:               # in this process: report each fit as it ends
                    done(c, k, _fold_fit(problem, u0, mask, p, max_nfev, tolerance, d))
        for c, k, job in jobs_list:
            done(c, k, job.result() if isinstance(job, Future) else job)
    finally:
        if owned is not None:
            owned.shutdown(cancel_futures=True)
    scores = []
    for c, (s, d) in enumerate(candidates):
        errors = [math.nan] * len(units)
        train_sq: list[float] = []
        vcost, tcost, evals = [], [], 0
        for k, fold in enumerate(folds):
            residual, cost, n_eval = results[(c, k)]
            held = set(fold.held_out)
            for i in fold.held_out:
                errors[i] = units[i].error(residual)
            train_sq.extend(units[i].error(residual) ** 2 for i in range(len(units)) if i not in held)
            vcost.append(0.5 * float(sum(float(residual[j]) ** 2 for i in fold.held_out for j in units[i].index)))
            tcost.append(cost)
            evals += n_eval
        scores.append(StrengthScore(
            strength=s, cv_error=float(np.sqrt(np.mean(np.square(errors)))),
            train_error=float(np.sqrt(np.mean(train_sq))) if train_sq else math.nan,
            validation_cost=tuple(vcost), train_cost=tuple(tcost), unit_errors=tuple(errors), evaluations=evals,
            directions=d))
    start_errors = tuple(u.error(r0) for u in units)
    start = StrengthScore(strength=math.inf, cv_error=float(np.sqrt(np.mean(np.square(start_errors)))),
                          train_error=float(np.sqrt(np.mean(np.square(start_errors)))),
                          validation_cost=(), train_cost=(), unit_errors=start_errors, evaluations=1)
    return CrossValidation(scheme=scheme, units=tuple(units), folds=tuple(folds), scores=tuple(scores),
                           wall_s=time.perf_counter() - t0, start=start)
