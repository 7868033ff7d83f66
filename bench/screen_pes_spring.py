"""Screen a one-parameter change of the PES spring by grid cross-validation (issue 12).

The PES enters the model only through its spring constant κ2 [N m] (MODEL.md M5, M7), so a
spring law that maps the nominal κ2 to an effective one, κ_eff = m(κ2; x), is screened exactly by
evaluating every target at κ_eff instead of κ2: no model code changes. The forms:

- ``scale``: κ_eff = x κ2 (a free length other than l_T2 between the clamps, or another modulus);
- ``series``: 1/κ_eff = 1/κ2 + 1/x (a compliant clamp of stiffness x in series);
- ``parallel``: κ_eff = κ2 + x (a fin-root or skin stiffness beside the PES).

For each x on the grid it evaluates the 25 paper targets with the other parameters of ``--params``
as they are and prints the in-sample RMS of the unweighted ln(model/paper). Then grid CV, as in
``docs/calibration.md``: each fold (leave one family out; 5-fold with seeds 0, 1, 2, the splits of
``calibrate --cv``) picks the x whose training items have the lowest RMS, and its held-out items
are scored at that x. Reported against ``--params`` as it is: the held-out RMS and the mean of
(held-out error² − start error²) ± its standard error over the items (< 0: better than the start).

Usage: python bench/screen_pes_spring.py --form scale --grid 0.7:1.2:0.05 [--params FILE] [--json FILE]
       python bench/screen_pes_spring.py --form series --grid 300,100,50,30,20,15
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from bench_common import ROOT, save_report

from fish_twin.calibration import targets as targets_module
from fish_twin.calibration.cv import Unit, data_units, make_splits
from fish_twin.calibration.fit import CalibrationData
from fish_twin.model.params import FishParams, load_params

FORMS: dict[str, Callable[[float, float], float]] = {
    "scale": lambda k2, x: x * k2,
    "series": lambda k2, x: 1.0 / (1.0 / k2 + 1.0 / x),
    "parallel": lambda k2, x: k2 + x,
}
NEUTRAL = {"scale": 1.0, "series": math.inf, "parallel": 0.0}


def _effective(form: Callable[[float, float], float], k2: float, *, x: float) -> float:
    return form(k2, x)


def parse_grid(text: str) -> list[float]:
    """``LO:HI:STEP`` (inclusive) or ``a,b,c``; the form's neutral value is added by the caller."""
    if ":" in text:
        lo, hi, step = (float(v) for v in text.split(":"))
        return [round(v, 12) for v in np.arange(lo, hi + step / 2, step)]
    return [float(v) for v in text.split(",")]


def unit_errors(params: FishParams, targets: targets_module.TargetSet, units: Sequence[Unit],
                law: Callable[[float], float]) -> np.ndarray:
    """Each unit's unweighted error with every target evaluated at κ_eff = law(κ2)."""
    original = targets_module.target_conditions

    def mapped(p: FishParams, ts: targets_module.TargetSet, t: targets_module.Target) -> list[tuple[float, float]]:
        return [(f, law(k2)) for f, k2 in original(p, ts, t)]

    targets_module.target_conditions = mapped     # evaluate() looks it up in its module at call time
    try:
        residual = targets_module.evaluate(params, targets).residual
    finally:
        targets_module.target_conditions = original
    return np.array([u.error(residual) for u in units])


def grid_cv(errors: dict[float, np.ndarray], start: np.ndarray, folds: Sequence[Any]) -> dict[str, Any]:
    """Each fold picks x by its training units' RMS; its held-out units are scored at that x."""
    held = np.zeros_like(start)
    picks = []
    for fold in folds:
        train = np.array([i not in fold.held_out for i in range(start.size)])
        best = min(errors, key=lambda x: float(np.mean(errors[x][train] ** 2)))
        picks.append(best)
        held[list(fold.held_out)] = errors[best][list(fold.held_out)]
    d = held ** 2 - start ** 2
    return {"held_out_rms": float(np.sqrt(np.mean(held ** 2))), "picks": picks,
            "mse_minus_start": [float(d.mean()), float(d.std(ddof=1) / math.sqrt(d.size))]}


def cv_schemes(errors: dict[float, np.ndarray], start: np.ndarray, units: Sequence[Unit],
               report: dict[str, Any]) -> None:
    """``grid_cv`` leaving one family out and 5-fold (seeds 0, 1, 2), printed and stored in ``report``."""
    schemes: list[tuple[str, int | str, int]] = [("groups", "groups", 0)]
    schemes += [(f"5-fold seed {seed}", 5, seed) for seed in (0, 1, 2)]
    for name, cv, seed in schemes:
        r = grid_cv(errors, start, make_splits(units, cv, seed))
        report[name] = r
        d, se = r["mse_minus_start"]
        print(f"{name:>16}: held out {r['held_out_rms']:.4f}  Δ MSE vs start {d:+.4f} ± {se:.4f}  "
              f"picks {', '.join(f'{x:g}' for x in r['picks'])}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--form", choices=sorted(FORMS), required=True)
    ap.add_argument("--grid", required=True, help="LO:HI:STEP or a,b,c (the form's x)")
    ap.add_argument("--params", type=Path, default=ROOT / "config" / "fish.yaml")
    ap.add_argument("--targets", type=Path, default=ROOT / "config" / "targets" / "paper_targets.yaml")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    form = FORMS[args.form]
    grid = sorted(set(parse_grid(args.grid)) | {NEUTRAL[args.form]})
    params = load_params(args.params)
    targets = targets_module.load_targets(args.targets)
    units = data_units(CalibrationData(targets=targets))
    errors = {x: unit_errors(params, targets, units, functools.partial(_effective, form, x=x)) for x in grid}
    start = errors[NEUTRAL[args.form]]
    report: dict[str, Any] = {"form": args.form, "params": str(args.params),
                              "start_rms": float(np.sqrt(np.mean(start ** 2))),
                              "in_sample_rms": {f"{x:g}": float(np.sqrt(np.mean(e ** 2))) for x, e in errors.items()}}
    print(f"{args.form}: in-sample RMS over {len(units)} items (start {report['start_rms']:.4f})")
    for x, rms in report["in_sample_rms"].items():
        print(f"  x = {x:>8}  {rms:.4f}")
    cv_schemes(errors, start, units, report)
    save_report(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
