"""``fish-twin calibrate`` with priors and cross-validation: options, the CV run and its tables."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from typing import Any

import numpy as np

from fish_twin.calibration.cv import CrossValidation, cross_validate, data_units, make_splits, parse_cv
from fish_twin.calibration.fit import CalibrationData, CalibrationResult, FishProblem, FreeParameter, calibrate
from fish_twin.calibration.free import current_value
from fish_twin.calibration.prior import DEFAULT_STRENGTHS, Prior, parse_prior, parse_strengths
from fish_twin.calibration.subspace import parse_directions
from fish_twin.model.errors import CalibrationError
from fish_twin.model.params import FishParams
from fish_twin.model.uncertainty import ParameterUncertainty

__all__ = ["add_cv_options", "cv_provenance", "cv_table", "directions_from_args", "fit_with_cv", "prior_from_args"]


def add_cv_options(p: argparse.ArgumentParser) -> None:
    """``--cv``, ``--prior-strength``, ``--prior-width``, ``--bag-block-s``."""
    p.add_argument("--cv", metavar="K|groups",
                   help="cross-validate: K folds of target items / bag blocks, or 'groups' (leave one group "
                        "out: a target family, a recording); chooses the prior strength")
    p.add_argument("--prior-strength", metavar="S[,S...]",
                   help="prior strength λ >= 0 (0: plain least squares; inf: keep the start); several are "
                        "compared by --cv (default with --cv: the free file's prior.strengths, else 0,0.03,0.3,3)")
    p.add_argument("--prior-width", type=float, metavar="W",
                   help="prior width for every free parameter without its own (ln units for log parameters)")
    p.add_argument("--directions", metavar="K[,K...]",
                   help="fit only the K leading directions of the prior-whitened Jacobian at the start and keep "
                        "the rest there, from one start ('all': every parameter, the default); several are compared "
                        "by --cv (default with --cv: the free file's directions, else all)")
    p.add_argument("--bag-block-s", type=float, metavar="S",
                   help="cut each bag into S-second time blocks (cross-validation units, grouped by bag)")


def prior_from_args(args: argparse.Namespace, raw: Any, params: FishParams,
                    free: list[FreeParameter]) -> tuple[Prior | None, tuple[float, ...]]:
    """The prior (None without one) and the strengths to use; raises :class:`CalibrationError`."""
    if args.prior_width is not None:
        raw = {**(raw or {}), "width": args.prior_width}
    prior = None
    if raw is not None:
        prior = parse_prior(raw, free, [current_value(params, p.name) for p in free])
    if args.prior_strength is not None:
        strengths = parse_strengths(args.prior_strength, source="--prior-strength")
    elif prior is None:
        strengths = (0.0,)
    elif args.cv is not None:
        strengths = parse_strengths(raw.get("strengths", list(DEFAULT_STRENGTHS)), source="prior.strengths")
    else:
        strengths = (1.0,)
    if prior is None and any(s > 0 for s in strengths):
        raise CalibrationError("--prior-strength > 0 needs a prior: a 'prior:' section in --free-file or --prior-width")
    if len(strengths) > 1 and args.cv is None:
        raise CalibrationError(f"--prior-strength {args.prior_strength}: several strengths need --cv to choose one")
    return prior, strengths


def directions_from_args(args: argparse.Namespace, raw: Any, n: int) -> tuple[int | None, ...]:
    """The numbers of fitted directions to compare (None: all); raises :class:`CalibrationError`."""
    if args.directions is not None:
        directions = parse_directions(args.directions, n)
    elif raw is not None and args.cv is not None:
        directions = parse_directions(raw, n, source="directions (free file)")
    else:
        directions = (None,)
    if len(directions) > 1 and args.cv is None:
        raise CalibrationError(f"--directions {args.directions}: several numbers of directions need --cv to "
                               "choose one")
    return directions


def fit_with_cv(args: argparse.Namespace, params: FishParams, free: list[FreeParameter], data: CalibrationData,
                prior: Prior | None, strengths: tuple[float, ...], jobs: int,
                directions: tuple[int | None, ...] = (None,)) -> CalibrationResult:
    """Cross-validate (when ``--cv``), then fit all data at the chosen strength and directions."""
    cv: CrossValidation | None = None
    strength = strengths[0]
    chosen = directions[0]

    def progress(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)
    if args.cv is not None:
        scheme = parse_cv(args.cv)
        units = data_units(data)
        folds = make_splits(units, scheme, seed=args.seed)
        problem = FishProblem(params, free, data)
        u0 = np.array([p.coordinate(current_value(params, p.name)) for p in free])
        size = len(data.labels())
        cv = cross_validate(problem, u0, units, folds, size, prior=prior, strengths=strengths, jobs=jobs,
                            max_nfev=args.max_evaluations, tolerance=args.tolerance,
                            scheme=f"{len(folds)}-fold" if scheme != "groups" else "leave one group out",
                            progress=progress, directions=directions)
        strength, chosen = cv.best.strength, cv.best.directions
        if math.isinf(strength):
            fitted = [s for s in cv.scores if not math.isinf(s.strength)]
            runner_up = ""
            if fitted and cv.start is not None:
                b = min(fitted, key=lambda s: s.cv_error)
                runner_up = "; the best fit, {}, {:.4f}: Δ MSE {:+.4f} ± {:.4f}".format(
                    b.label, b.cv_error, *b.versus(cv.start))
            progress(f"cross-validation keeps the start (λ = inf): no fit predicts the held-out items better than "
                     f"it does (held-out error {cv.best.cv_error:.4f}{runner_up})")
        elif cv.start is not None and cv.best.cv_error >= cv.start.cv_error:
            progress(f"WARNING: the best held-out error ({cv.best.cv_error:.4f} at {cv.best.label}) is not below "
                     f"the start's own ({cv.start.cv_error:.4f}): this calibration does not predict better than "
                     "its start; add inf to --prior-strength to keep it")
    use = prior.with_strength(strength) if prior is not None and strength > 0 else None
    result = calibrate(params, free, data, prior=use, starts=args.starts, seed=args.seed, jobs=jobs,
                       max_nfev=args.max_evaluations, tolerance=args.tolerance, progress=progress,
                       directions=chosen)
    uncertainty = ParameterUncertainty(tuple(p.name for p in free), tuple(p.log for p in free),
                                       tuple(tuple(float(v) for v in row) for row in result.covariance))
    return dataclasses.replace(result, cross_validation=cv,
                               params=dataclasses.replace(result.params, uncertainty=uncertainty))


def cv_table(cv: CrossValidation) -> str:
    """Per candidate (λ, K): train and CV rms error, the worst group; then each unit's held-out error."""
    subspace = any(s.directions is not None for s in cv.scores)
    head = "λ, K directions" if subspace else "prior strength λ"
    out = [f"cross-validation: {cv.scheme}, {len(cv.folds)} folds over {len(cv.units)} units "
           f"({cv.wall_s:.0f} s)",
           f"{head:>17} {'train rms':>10} {'CV rms':>9} {'Δ MSE vs start ± SE':>21}  worst group (CV rms)"]
    if cv.start is not None:
        g, e = cv.start.worst_group(cv.units)
        out.append(f"{'start, no fit':>17} {'':>10} {cv.start.cv_error:>9.4f} {'':>21}  {g} ({e:.3f})")
    for s in cv.scores:
        g, e = s.worst_group(cv.units)
        mark = "  <- chosen" if s is cv.best else ""
        name = s.label if subspace else f"{s.strength:g}"
        diff = "" if cv.start is None else "{:+.4f} ± {:.4f}".format(*s.versus(cv.start))
        out.append(f"{name:>17} {s.train_error:>10.4f} {s.cv_error:>9.4f} {diff:>21}  {g} ({e:.3f}){mark}")
    best = cv.best
    if best.train_cost:
        out.append(f"per fold at {best.label}: fitted (train) cost ½Σr² / held-out (validation) cost ½Σr², weighted:")
        out += [f"  {f.name:<24} {t:>10.5g} / {v:.5g}"
                for f, t, v in zip(cv.folds, best.train_cost, best.validation_cost, strict=True)]
    if cv.start is not None:
        out.append("Δ MSE vs start: mean over units of (held-out error² − start error²), < 0 predicts better; "
                   "± its paired standard error over units")
    out.append(f"held-out error per unit at {best.label} (ln model/target; rms for a recording):")
    out += [f"  {u.label:<24} {u.group:<22} {e:+.4f}" for u, e in zip(cv.units, best.unit_errors, strict=True)]
    return "\n".join(out)


def cv_provenance(result: CalibrationResult) -> dict[str, str]:
    """Provenance keys of the prior and the cross-validation."""
    prior = result.prior
    kept = [p.name for p in result.parameters if p.kept_at_prior]
    out = {"prior": prior.describe() if prior is not None else "none",
           "prior_strength": f"{prior.strength:g}" if prior is not None else "0",
           "kept_at_prior": ", ".join(kept) or "none",
           "data_share": ", ".join(f"{p.name}={p.data_share:.2f}" for p in result.parameters)}
    sub = result.subspace
    out["fitted_directions"] = "all (every free parameter)" if sub is None else (
        f"{sub.rank} of {len(result.free)} (whitened SVD at the start; the rest kept there): "
        + "; ".join(sub.describe(result.free)))
    cv = result.cross_validation
    out["cross_validation"] = json.dumps(cv.summary(), ensure_ascii=False) if cv is not None else "none"
    return out
