"""Benchmark of simulated time in lockstep: the achieved factor at max, CPU per node, no loss.

``run_twin.py --sim --real-time-factor max --sim-duration S`` with and without ``--record``:
the factor the commander reports (simulated seconds per wall second from its first command to
the last), each node's CPU over the run (from /proc, read before the graph stops; as a share of the wall
time from "all nodes ready", which includes the lockstep's start, and per command), and the
final counters (every command handled by tail_dynamics and motor_power, and recorded).

With ``--base COMMIT`` the same cases run from a git worktree of that commit and from this tree,
interleaved (base, this, base, this), each in its own process with its tree's package first on
``PYTHONPATH``: a speed-up measured side by side in one run.

Usage: python bench/bench_sim.py [--seconds S] [--repeats N] [--ab-printed] [--base COMMIT] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_common import base_worktree, cpu_seconds, running_graph, save_report

from fish_twin.runtime.domains import claim_domain

ROOT = Path(__file__).resolve().parents[1]
DRIVER = ("import json, sys; sys.path.insert(0, {bench!r}); import bench_sim; "
          "print('RESULT ' + json.dumps(bench_sim.run({seconds}, {record}, 'max', {params})))")


def run_in(tree: Path, seconds: float, record: bool, params: Path | None) -> dict[str, Any]:
    """:func:`run` from another source tree (its package first on PYTHONPATH), in a fresh process."""
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    code = DRIVER.format(bench=str(tree / "bench"), seconds=seconds, record=record,
                         params=repr(str(params)) if params else None)
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True,
                         timeout=seconds + 400, check=True).stdout
    line = next(x for x in out.splitlines() if x.startswith("RESULT "))
    result: dict[str, Any] = json.loads(line[len("RESULT "):])
    return result


def run(seconds: float, record: bool, factor: str, params: Path | str | None = None) -> dict[str, Any]:
    domain = claim_domain(120, 200).domain
    args = ["--sim", "--real-time-factor", factor, "--sim-duration", str(seconds)]
    if params is not None:
        args += ["--fish-params", str(params)]
    with tempfile.TemporaryDirectory(prefix="fish_twin_bench_") as tmp:     # the bag goes with it
        return _measured_run(domain, args + (["--record", str(Path(tmp) / "bag")] if record else []), record)


def _measured_run(domain: int, args: list[str], record: bool) -> dict[str, Any]:
    with running_graph(domain, *args) as graph:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        pids = {name: p[-1] for name, p in graph.pids.items()}
        cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
        t0 = time.monotonic()
        assert graph.wait_for_line(r"sim run complete", 300), graph.output()[-2000:]
        wall = time.monotonic() - t0
        cpu = {name: (cpu_seconds(pid) - cpu0[name]) / wall for name, pid in pids.items()}
        assert graph.proc.wait(60) == 0
        out = graph.output()
    factor_seen = float(re.search(r"×([\d.]+) \(requested", out).group(1))
    sent = int(re.search(r"reel_commander sent (\d+) commands", out).group(1))
    tail = int(re.search(r"tail_dynamics accepted (\d+) commands, (\d+) missing", out).group(1))
    motor = int(re.search(r"motor_power published (\d+) samples", out).group(1))
    result: dict[str, Any] = {"factor": factor_seen, "sent": sent, "tail": tail, "motor": motor,
                              "lossless": sent == tail == motor, "cpu": cpu, "cpu_total": sum(cpu.values()),
                              # CPU per command [µs]: what a factor costs, whatever the start-up wait.
                              "cpu_us_per_command": {name: 1e6 * c * wall / max(sent, 1) for name, c in cpu.items()}}
    if record:
        m = re.search(r"/motor/state=(\d+)", out)
        result["recorded_motor_state"] = int(m.group(1)) if m else 0
        result["lossless"] = result["lossless"] and result["recorded_motor_state"] == sent
    return result


def per_command(runs: list[dict[str, Any]]) -> str:
    """"; per command tail 123 µs, …, total 456 µs" (medians), or "" for runs that do not report it."""
    if not all("cpu_us_per_command" in r for r in runs):
        return ""
    us = {k: statistics.median(r["cpu_us_per_command"][k] for r in runs) for k in runs[0]["cpu_us_per_command"]}
    total = statistics.median(sum(r["cpu_us_per_command"].values()) for r in runs)
    return "; per command " + ", ".join(f"{k} {v:.0f} µs" for k, v in sorted(us.items())) + f", total {total:.0f} µs"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--ab-printed", action="store_true",
                    help="also run config/fish_printed_model.yaml, interleaved with the default")
    ap.add_argument("--base", help="also run each case from this commit, interleaved (before/after)")
    args = ap.parse_args()
    if args.base:
        return compare(args)
    report: dict[str, Any] = {"seconds": args.seconds, "runs": {}}
    printed = Path(__file__).resolve().parents[1] / "config" / "fish_printed_model.yaml"
    cases = [(False, None), (True, None)]
    if args.ab_printed:
        cases = [(False, None), (False, printed), (True, None), (True, printed)]
    for record, params in cases:
        name = ("max, with recorder" if record else "max") + (", printed model" if params else "")
        runs = [run(args.seconds, record, "max", params) for _ in range(args.repeats)]
        report["runs"][name] = runs
        factors = [r["factor"] for r in runs]
        cpu = {k: statistics.median(r["cpu"][k] for r in runs) for k in runs[0]["cpu"]}
        print(f"{name:20s} ×{min(factors):.2f}–{max(factors):.2f} real time, lossless "
              f"{sum(r['lossless'] for r in runs)}/{len(runs)}; CPU "
              + ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(cpu.items())) + per_command(runs))
    if args.json:
        save_report(report, str(args.json))
    return 0


def compare(args: argparse.Namespace) -> int:
    """Each case from ``--base`` and from this tree, interleaved; factors and CPU side by side."""
    report: dict[str, Any] = {"seconds": args.seconds, "base": args.base, "runs": {}}
    with base_worktree(args.base) as base:
        for record in (False, True):
            name = "max, with recorder" if record else "max"
            for _ in range(args.repeats):
                for label, tree in (("before", base), ("after", ROOT)):
                    report["runs"].setdefault(f"{name} {label}", []).append(
                        run_in(tree, args.seconds, record, None))
    for key, runs in report["runs"].items():
        factors = [r["factor"] for r in runs]
        cpu = {k: statistics.median(r["cpu"][k] for r in runs) for k in runs[0]["cpu"]}
        print(f"{key:27s} ×{min(factors):.2f}–{max(factors):.2f}, lossless {sum(r['lossless'] for r in runs)}/"
              f"{len(runs)}; CPU " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(cpu.items()))
              + f"; total {100 * statistics.median(r['cpu_total'] for r in runs):.0f} %" + per_command(runs))
    for name in ("max", "max, with recorder"):
        pairs = zip(report["runs"][f"{name} before"], report["runs"][f"{name} after"], strict=True)
        ratios = [a["factor"] / b["factor"] for b, a in pairs]
        print(f"{name}: after/before factor, per interleaved pair: " + ", ".join(f"×{r:.2f}" for r in ratios))
    if args.json:
        save_report(report, str(args.json))
    return 0


if __name__ == "__main__":
    sys.exit(main())
