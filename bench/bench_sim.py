"""Benchmark of simulated time in lockstep: the achieved factor at max, CPU per node, no loss.

``run_twin.py --sim --real-time-factor max --sim-duration S`` with and without ``--record``:
the factor the commander reports (simulated seconds per wall second from its first command to
the last), each node's CPU over the run (from /proc, read before the graph stops), and the
final counters (every command handled by tail_dynamics and motor_power, and recorded).

Usage: python bench/bench_sim.py [--seconds S] [--repeats N] [--json FILE]
"""

from __future__ import annotations

import argparse
import random
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_common import cpu_seconds, running_graph, save_report


def run(seconds: float, record: bool, factor: str, params: Path | None = None) -> dict[str, Any]:
    domain = random.randint(120, 200)
    args = ["--sim", "--real-time-factor", factor, "--sim-duration", str(seconds)]
    if params is not None:
        args += ["--fish-params", str(params)]
    bag = Path(tempfile.mkdtemp()) / "bag"
    if record:
        args += ["--record", str(bag)]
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
                              "lossless": sent == tail == motor, "cpu": cpu, "cpu_total": sum(cpu.values())}
    if record:
        m = re.search(r"/motor/state=(\d+)", out)
        result["recorded_motor_state"] = int(m.group(1)) if m else 0
        result["lossless"] = result["lossless"] and result["recorded_motor_state"] == sent
    return result


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--ab-printed", action="store_true",
                    help="also run config/fish_printed_model.yaml, interleaved with the default")
    args = ap.parse_args()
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
              + ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(cpu.items())))
    if args.json:
        save_report(report, str(args.json))
    return 0


if __name__ == "__main__":
    sys.exit(main())
