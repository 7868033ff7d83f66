"""Benchmark of cross-validated calibration (issue 12): a 5-fold calibration of the default variant.

The shipped default's own recipe: its start file (provenance), the free parameters and prior of
its variant's ``config/calibrate_<variant>.yaml`` and that file's grid of prior strengths — what
``fish-twin calibrate --cv 5`` runs. One run measures, side by side:
- the 5 folds × every strength, folds on 2 processes (one fit each), then the final fit of all
  data at the chosen λ with its Jacobian on 2 processes: the "5-fold calibration" (target:
  < 5 min on 2 cores);
- the same folds one after another on 1 process, unless ``--skip-serial``;
- peak memory: max RSS of this process and of the workers.

Usage: python bench/bench_cv.py [--json FILE] [--skip-serial] [--folds K]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from bench_common import save_report

from fish_twin.calibration.cv import cross_validate, data_units, make_splits
from fish_twin.calibration.fit import CalibrationData, FishProblem, calibrate, parse_free
from fish_twin.calibration.free import current_value
from fish_twin.calibration.prior import parse_prior, parse_strengths
from fish_twin.calibration.targets import load_targets
from fish_twin.model.params import load_params

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", default=None)
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--skip-serial", action="store_true", help="skip the 1-process folds")
    args = ap.parse_args()
    default = load_params(ROOT / "config" / "fish.yaml")
    prov = default.provenance
    start = load_params(ROOT / prov["start_parameters"])
    variant = "reactive" if default.model.hydrodynamics.value == "morison_reactive" else "morison"
    recipe = yaml.safe_load((ROOT / "config" / f"calibrate_{variant}.yaml").read_text(encoding="utf-8"))
    free = parse_free(recipe["free"], start)
    strengths = parse_strengths(recipe["prior"]["strengths"])
    prior = parse_prior(recipe.get("prior"), free, [current_value(start, p.name) for p in free])
    targets = load_targets(ROOT / "config" / "targets" / "paper_targets.yaml")
    data = CalibrationData(targets=targets)
    units = data_units(data)
    folds = make_splits(units, args.folds, seed=0)
    problem = FishProblem(start, free, data)
    u0 = np.array([p.coordinate(current_value(start, p.name)) for p in free])
    report: dict[str, Any] = {"variant": variant, "start": prov["start_parameters"], "free_parameters": len(free),
                              "strengths": list(strengths), "folds": len(folds), "units": len(units)}

    runs = [2] if args.skip_serial else [2, 1]
    for jobs in runs:
        t0 = time.perf_counter()
        cv = cross_validate(problem, u0, units, folds, len(data.labels()), prior=prior, strengths=strengths,
                            jobs=jobs)
        wall = time.perf_counter() - t0
        report[f"folds_jobs{jobs}"] = {
            "wall_s": wall, "evaluations": sum(s.evaluations for s in cv.scores),
            "chosen_strength": cv.best.strength, "start_error": cv.start.cv_error if cv.start else None,
            "cv_error": {f"{s.strength:g}": s.cv_error for s in cv.scores}}
        strength = cv.best.strength
    t0 = time.perf_counter()
    final = calibrate(start, free, data, prior=prior.with_strength(strength) if strength > 0 else None, jobs=2)
    report["final_fit_jobs2"] = {"wall_s": time.perf_counter() - t0, "evaluations": final.evaluations,
                                 "cost": final.cost,
                                 "kept_at_prior": [p.name for p in final.parameters if p.kept_at_prior]}
    total = report["folds_jobs2"]["wall_s"] + report["final_fit_jobs2"]["wall_s"]
    report["five_fold_calibration_s"] = total
    if not args.skip_serial:
        report["ratio_serial_over_parallel_folds"] = report["folds_jobs1"]["wall_s"] / report["folds_jobs2"]["wall_s"]
    report["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    report["max_rss_workers_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    report["target_met"] = total < 300.0
    yaml.safe_dump(report, sys.stdout, sort_keys=False)
    save_report(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
