"""Wall-time mode before and after a change, side by side in one run (interleaved A/B/A/B).

Checks out ``--base`` into a temporary git worktree and runs ``bench_graph.wall_run`` (1 kHz,
burst 3, ``--seconds``) from each tree alternately, each in its own process with that tree's
package first on ``PYTHONPATH`` (the same virtualenv). Prints delivered %, latency p50/p99 and
CPU per node for both.

Usage: python bench/bench_wall_ab.py --base COMMIT [--seconds 20] [--repeats 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

from bench_common import base_worktree, save_report

ROOT = Path(__file__).resolve().parents[1]
DRIVER = ("import json, sys; sys.path.insert(0, {bench!r}); import bench_graph; "
          "print('RESULT ' + json.dumps(bench_graph.wall_run({seconds}, 3)))")


def run(tree: Path, seconds: float) -> dict[str, Any]:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    code = DRIVER.format(bench=str(tree / "bench"), seconds=seconds)
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True,
                         timeout=seconds + 180, check=True).stdout
    line = next(x for x in out.splitlines() if x.startswith("RESULT "))
    result: dict[str, Any] = json.loads(line[len("RESULT "):])
    return result


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    report: dict[str, Any] = {"base": args.base, "before": [], "after": []}
    with base_worktree(args.base) as base:
        for _ in range(args.repeats):
            report["before"].append(run(base, args.seconds))
            report["after"].append(run(ROOT, args.seconds))
    for name in ("before", "after"):
        for r in report[name]:
            cpu = ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(r["cpu_per_node"].items()))
            print(f"{name:6s} delivered {100 * r['delivered_tail']:.3f} % / {100 * r['delivered_motor']:.3f} %, "
                  f"p50 {r['latency_p50_ms']:.2f} ms, p99 {r['latency_p99_ms_median_of_1s']:.2f} ms; "
                  f"CPU {cpu}; total {100 * r['cpu_graph_total']:.0f} %")
    med = {n: statistics.median(r["cpu_graph_total"] for r in report[n]) for n in ("before", "after")}
    print(f"graph CPU, median: before {100 * med['before']:.0f} %, after {100 * med['after']:.0f} %")
    if args.json:
        save_report(report, str(args.json))
    return 0


if __name__ == "__main__":
    sys.exit(main())
