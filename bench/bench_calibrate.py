"""Benchmark of calibration (issue: reactive hydrodynamics and calibration).

Side by side in one run (the machine is shared and noisy, so ratios matter more than times):
- one evaluation of the 25 paper targets: every steady condition (f, κ2) of the targets in
  step-count batches vs. one steady state per condition, and warm-started from nearby
  parameters (as each Jacobian column is) vs. cold;
- the from-rest runs of the targets (every condition on one time grid): the compiled kernel,
  one call per condition, vs. the numpy batch path;
- one calibration (from MODEL.md §8, config/start/) of the 10 free parameters of
  config/calibrate_morison.yaml against the 25
  targets, with the Jacobian on 2 processes and on 1 (target: < 2 min on 2 cores);
- peak memory: tracemalloc of one evaluation, max RSS of this process and of the workers.

Usage: python bench/bench_calibrate.py [--json FILE] [--skip-serial]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import yaml
from bench_common import save_report

from fish_twin.calibration.fit import CalibrationData, calibrate, parse_free
from fish_twin.calibration.targets import METRICS, evaluate, load_targets, target_conditions
from fish_twin.model import tail_kernel
from fish_twin.model.from_rest import from_rest_batch
from fish_twin.model.params import load_params
from fish_twin.model.steady_state import periodic_steady_state

ROOT = Path(__file__).resolve().parents[1]


def median_time(fn: Any, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", default=None)
    ap.add_argument("--skip-serial", action="store_true", help="skip the 1-process calibration")
    args = ap.parse_args()
    params = load_params(ROOT / "config" / "start" / "fish_model_md8.yaml")   # MODEL.md §8, the calibration start
    targets = load_targets(ROOT / "config" / "targets" / "paper_targets.yaml")
    free = parse_free(yaml.safe_load((ROOT / "config" / "calibrate_morison.yaml").read_text())["free"], params)
    report: dict[str, Any] = {"targets": len(targets.items), "free_parameters": len(free)}

    conds = sorted({c for t in targets.items if METRICS[t.metric].kind == "steady"
                    for c in target_conditions(params, targets, t)})
    base = evaluate(params, targets)
    near = params.replace(**{"fin_link.mass": params.fin_link.mass * (1 + 1e-6)})
    report["steady_conditions"] = len(conds)
    report["evaluation_batched_s"] = median_time(lambda: evaluate(params, targets))
    report["evaluation_warm_s"] = median_time(lambda: evaluate(near, targets, warm_start=base.warm_start))
    report["steady_states_one_by_one_s"] = median_time(
        lambda: [periodic_steady_state(params, f, k2) for f, k2 in conds], repeats=1)
    report["ratio_one_by_one_over_batched"] = report["steady_states_one_by_one_s"] / report["evaluation_batched_s"]
    report["ratio_cold_over_warm"] = report["evaluation_batched_s"] / report["evaluation_warm_s"]
    rest = sorted({c for t in targets.items if METRICS[t.metric].kind == "from_rest"
                   for c in target_conditions(params, targets, t)})
    report["from_rest_conditions"] = len(rest)
    if tail_kernel.AVAILABLE:
        def run_rest() -> None:
            from_rest_batch(params, [c[0] for c in rest], [c[1] for c in rest], targets.from_rest_window_s)
        report["from_rest_kernel_s"] = median_time(run_rest)
        tail_kernel.AVAILABLE = False
        try:
            report["from_rest_numpy_s"] = median_time(run_rest)
        finally:
            tail_kernel.AVAILABLE = True
        report["ratio_from_rest_numpy_over_kernel"] = report["from_rest_numpy_s"] / report["from_rest_kernel_s"]
    tracemalloc.start()
    evaluate(params, targets)
    report["evaluation_peak_traced_mb"] = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()

    for jobs in ([2] if args.skip_serial else [2, 1]):
        t0 = time.perf_counter()
        result = calibrate(params, free, CalibrationData(targets=targets), jobs=jobs)
        wall = time.perf_counter() - t0
        report[f"calibration_jobs{jobs}"] = {
            "wall_s": wall, "evaluations": result.evaluations, "cost_start": result.cost_start,
            "cost": result.cost, "not_identifiable": [p.name for p in result.parameters if not p.identifiable]}
    if not args.skip_serial:
        report["ratio_serial_over_parallel"] = (report["calibration_jobs1"]["wall_s"]
                                                / report["calibration_jobs2"]["wall_s"])
    report["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    report["max_rss_workers_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    report["target_met"] = report["calibration_jobs2"]["wall_s"] < 120.0
    yaml.safe_dump(report, sys.stdout, sort_keys=False)
    save_report(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
