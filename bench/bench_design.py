"""Benchmark of ``design``: a mission of 40 frequencies (0.5…10 Hz) × 25 PES stocks = 1000 (f, κ2)
steady states, and 20 AES stocks on each (500 pairs), side by side in one run:

- the previous implementation (``git show BASE:src/fish_twin/model/steady_state.py``: numpy RK4,
  Newton with a finite-difference Jacobian every iteration, one batch per PES stock), loaded
  from the repository's history so that both run on this machine in the same minutes;
- today's numpy path (Broyden updates after the first Jacobian, one batch), kernel off;
- the compiled kernel, one thread and two threads (the integrator releases the GIL).

Same grid (N from the stiffest condition) and tolerances in all four; the best pair and its
variance must agree. Repeats are interleaved and the median kept; peak memory by tracemalloc
and the process's max RSS.

Usage: python bench/bench_design.py [--repeats N] [--base COMMIT] [--json FILE]
"""

from __future__ import annotations

import argparse
import importlib.util
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from bench_common import save_report

from fish_twin.model import design as design_module
from fish_twin.model import tail_kernel
from fish_twin.model.design import Mission, design
from fish_twin.model.params import load_params

ROOT = Path(__file__).resolve().parents[1]
FREQUENCIES = list(np.linspace(0.5, 10.0, 40))
PES = list(np.linspace(0.2e-3, 0.8e-3, 25))
AES = [d * 1e-4 for d in range(1, 21)]


def old_steady_state(base: str) -> Any:
    """The steady-state module as it was at ``base`` (imports resolve against today's package)."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{base}:src/fish_twin/model/steady_state.py"],
                          check=True, capture_output=True, text=True).stdout
    with tempfile.TemporaryDirectory(prefix="fish_twin_bench_") as tmp:
        path = Path(tmp) / "steady_state_old.py"
        path.write_text(text, encoding="utf-8")
        spec = importlib.util.spec_from_file_location("steady_state_old", path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules["steady_state_old"] = module          # dataclasses look their module up
        spec.loader.exec_module(module)
    return module


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--base", default="f667eea", help="commit of the previous integrator")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    params = load_params()
    mission = Mission.of(FREQUENCIES, [1.0] * len(FREQUENCIES))
    old = old_steady_state(args.base)
    steps = design_module.default_steps_per_cycle(
        params, np.tile(FREQUENCIES, len(PES)), np.repeat(design_module.pes_stiffness(params, np.asarray(PES)),
                                                          len(FREQUENCIES)))

    def previous() -> Any:
        # the old per-PES loop around the old solver, on the same grid
        real = design_module.periodic_steady_state
        design_module.periodic_steady_state = lambda p, f, k, **kw: old.periodic_steady_state(
            p, f, k, steps_per_cycle=steps)
        real_batches = design_module._pes_batches
        design_module._pes_batches = lambda p, m, pes, conv, workers=1: [
            real_batches(p, m, [k], conv)[0] for k in pes]
        try:
            return design(params, mission, aes_thicknesses=AES, pes_thicknesses=PES)
        finally:
            design_module.periodic_steady_state = real
            design_module._pes_batches = real_batches

    def numpy_path() -> Any:
        tail_kernel.AVAILABLE = False
        try:
            return design(params, mission, aes_thicknesses=AES, pes_thicknesses=PES)
        finally:
            tail_kernel.AVAILABLE = True

    runs: dict[str, Callable[[], Any]] = {
        "previous (numpy, Newton-FD, per PES)": previous,
        "numpy, Broyden, one batch": numpy_path,
        "kernel, 1 thread": lambda: design(params, mission, aes_thicknesses=AES, pes_thicknesses=PES, workers=1),
        "kernel, 2 threads": lambda: design(params, mission, aes_thicknesses=AES, pes_thicknesses=PES, workers=2),
    }
    design(params, Mission.of([3.0], [1.0]), aes_thicknesses=AES[:2], pes_thicknesses=PES[:1])   # compile
    times: dict[str, list[float]] = {k: [] for k in runs}
    results: dict[str, Any] = {}
    for _ in range(args.repeats):
        for name, fn in runs.items():
            t0 = time.perf_counter()
            results[name] = fn()
            times[name].append(time.perf_counter() - t0)
    reference = results["previous (numpy, Newton-FD, per PES)"].best
    for name, res in results.items():
        assert res.best is not None and reference is not None
        assert (res.best.aes_thickness, res.best.pes_thickness) == (reference.aes_thickness, reference.pes_thickness)
        assert abs(res.best.variance / reference.variance - 1.0) < 1e-6, (name, res.best.variance, reference.variance)
    tracemalloc.start()
    design(params, mission, aes_thicknesses=AES, pes_thicknesses=PES, workers=2)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    base_time = statistics.median(times["previous (numpy, Newton-FD, per PES)"])
    report: dict[str, Any] = {"conditions": len(FREQUENCIES) * len(PES), "pairs": len(PES) * len(AES),
                              "steps_per_cycle": steps, "repeats": args.repeats}
    print(f"design over {report['conditions']} (f, κ2) conditions, {report['pairs']} pairs, N = {steps}, "
          f"median of {args.repeats}:")
    for name, ts in times.items():
        med = statistics.median(ts)
        report[name] = {"median_s": med, "all_s": ts, "speedup_vs_previous": base_time / med}
        print(f"  {name:40s} {med:7.3f} s   ×{base_time / med:5.1f}")
    report["peak_traced_mib"] = peak / 2**20
    report["max_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"  peak memory (kernel, 2 threads): {report['peak_traced_mib']:.0f} MiB traced, "
          f"max RSS {report['max_rss_mib']:.0f} MiB; best pair identical in all four")
    if args.json:
        save_report(report, str(args.json))
    return 0


if __name__ == "__main__":
    sys.exit(main())
