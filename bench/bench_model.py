"""Benchmark of the physics core (issue: physics core and offline CLI).

Measures, side by side in one run (the machine is shared and noisy, so ratios matter more
than absolute times):
- one periodic steady state at 6 Hz (median of repeats);
- the full map, 15 frequencies (0.5…7.5 Hz) × 7 PES thicknesses (0.2…0.8 mm), one batch;
- κ1* in closed form (one steady state + M14) against "the paper's way", a bounded scalar search
  over κ1 that re-simulates for every evaluation, at equal accuracy. The re-simulation is done
  two ways: (a) from rest until the cycle-to-cycle change is < 1e-8 rad, as a plain time
  integration would; (b) with our own shooting solver (the fairest, hardest baseline);
- peak memory (tracemalloc) of the map, and the process's max RSS.

Usage: python bench/bench_model.py [--repeats N] [--json FILE]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np
from bench_common import save_report
from scipy.optimize import minimize_scalar

from fish_twin.model.analysis import stiffness_map, tune
from fish_twin.model.params import load_params
from fish_twin.model.steady_state import periodic_steady_state, settle_from_rest
from fish_twin.model.stiffness import aes_stiffness_bounds


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", default=None)
    ap.add_argument("--full", action="store_true", help="search all 105 map conditions (~5 min)")
    args = ap.parse_args()
    params = load_params()
    f, k2 = 6.0, params.pes_stiffness
    freqs = np.linspace(0.5, 7.5, 15)
    pes = np.arange(2, 9) * 1e-4

    periodic_steady_state(params, f, k2)          # warm-up (imports, caches)
    t_ss, traj = timed(lambda: periodic_steady_state(params, f, k2), args.repeats * 4)
    t_map, result = timed(lambda: stiffness_map(params, freqs, pes), args.repeats)

    tracemalloc.start()
    stiffness_map(params, freqs, pes)
    _, peak_map = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    t_closed, closed = timed(lambda: tune(params, f, k2), args.repeats)
    lower, upper = aes_stiffness_bounds(params, f, k2, traj)
    xatol = 1e-6 * closed.aes_stiffness_optimal

    def search(simulate: Callable[[], Any]) -> tuple[float, int]:
        count = 0

        def variance(k1: float) -> float:
            nonlocal count
            count += 1
            return float(simulate().motor_power(k1).var())
        res = minimize_scalar(variance, bounds=(lower, upper), method="bounded", options={"xatol": xatol})
        return float(res.x), count

    t_settle, (k_settle, n_settle) = timed(lambda: search(lambda: settle_from_rest(params, f, k2)), 1)
    t_shoot, (k_shoot, n_shoot) = timed(lambda: search(lambda: periodic_steady_state(params, f, k2)),
                                        max(1, args.repeats // 2))

    # The map the paper's way: the same search for each condition (all 105 with --full, else one
    # per frequency cycling through the PES thicknesses, and the time scaled to 105 conditions).
    t0 = time.perf_counter()
    map_k = np.full((freqs.size, pes.size), np.nan)
    evaluations = 0
    cells = [(i, j) for i in range(freqs.size) for j in range(pes.size)
             if args.full or j == i % pes.size]
    for i, j in cells:
        fi, k2j = freqs[i], result.pes_stiffness[j]
        probe = periodic_steady_state(params, fi, k2j)
        lo, _ = aes_stiffness_bounds(params, fi, k2j, probe)
        res = minimize_scalar(
            lambda k1, fi=fi, k2j=k2j: float(settle_from_rest(params, fi, k2j).motor_power(k1).var()),
            bounds=(lo, upper), method="bounded",
            options={"xatol": 1e-6 * result.aes_stiffness_optimal[i, j]})
        map_k[i, j] = res.x
        evaluations += int(res.nfev)
    t_map_search = (time.perf_counter() - t0) * freqs.size * pes.size / len(cells)
    done = np.isfinite(map_k)
    report = {
        "steady_state_6hz_s": t_ss,
        "steady_state_newton_iterations": traj.iterations,
        "steady_state_residual_rad": float(traj.residual[0]),
        "map_15x7_s": t_map,
        "map_peak_memory_mib": peak_map / 2**20,
        "closed_form_tune_6hz_s": t_closed,
        "kappa1_star_closed": closed.aes_stiffness_optimal,
        "search_settle_6hz_s": t_settle,
        "search_settle_evaluations": n_settle,
        "search_shoot_6hz_s": t_shoot,
        "search_shoot_evaluations": n_shoot,
        "ratio_6hz_vs_search_settle": t_settle / t_closed,
        "ratio_6hz_vs_search_shoot": t_shoot / t_closed,
        "agreement_6hz_settle_rel": abs(k_settle / closed.aes_stiffness_optimal - 1),
        "agreement_6hz_shoot_rel": abs(k_shoot / closed.aes_stiffness_optimal - 1),
        "map_search_conditions_run": len(cells),
        "map_search_settle_s_for_105": t_map_search,
        "map_search_evaluations": evaluations,
        "ratio_map_vs_search_settle": t_map_search / t_map,
        "agreement_map_max_rel": float(np.max(np.abs(map_k[done] / result.aes_stiffness_optimal[done] - 1))),
        "max_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    width = max(map(len, report))
    for key, value in report.items():
        print(f"{key:<{width}}  {value:.6g}" if isinstance(value, float) else f"{key:<{width}}  {value}")
    save_report(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
