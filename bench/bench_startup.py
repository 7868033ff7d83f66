"""Node start-up: each node module's import time and peak memory, and a default graph's time to
"all nodes ready" (each node's ready line too). With ``--base COMMIT`` the same from that commit,
side by side: its tree is checked out into a temporary git worktree and put first on
``PYTHONPATH`` (the same virtualenv), and the two trees alternate round by round.

Usage: python bench/bench_startup.py [--rounds 3] [--base COMMIT] [--json FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
NODES = ("tail_dynamics", "motor_power", "reel_commander", "stiffness_tuner", "stiffness_scheduler", "bag_recorder")
IMPORT = ("import resource, time; t = time.perf_counter(); import fish_twin.nodes.{node}; "
          "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
def _env(tree: Path) -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(tree / "src"))


def import_time(tree: Path, node: str) -> tuple[float, float]:
    """(import time [s], peak RSS [MiB]) of ``fish_twin.nodes.<node>`` in a fresh process."""
    out = subprocess.run([sys.executable, "-c", IMPORT.format(node=node)], cwd=tree, env=_env(tree),
                         capture_output=True, text=True, timeout=120, check=True).stdout.split()
    return float(out[-2]), float(out[-1]) / 1024.0


def graph_ready(tree: Path) -> dict[str, float]:
    """Seconds from the launch to each node's ready line and to "all nodes ready" (key ``all``)."""
    out = subprocess.run([sys.executable, __file__, "--child", str(tree)], cwd=tree, env=_env(tree),
                         capture_output=True, text=True, timeout=180, check=True).stdout
    line = next(x for x in out.splitlines() if x.startswith("RESULT "))
    result: dict[str, float] = json.loads(line[len("RESULT "):])
    return result


def _child(tree: Path) -> None:
    """In a process of its own: launch ``tree``'s default graph (its launcher and test helper)."""
    sys.path.insert(0, str(tree))
    from test.graph_process import running_graph
    from test.ros_helpers import private_domain
    pattern = re.compile(r"\[fish_twin\] ready: /fish/(\w+)|all nodes (ready)")
    seen: dict[str, float] = {}
    t0 = time.monotonic()
    with running_graph(private_domain()) as graph:
        read = 0
        while "all" not in seen and time.monotonic() - t0 < 60:
            lines = list(graph.lines)
            for line in lines[read:]:
                if m := pattern.search(line):
                    seen[m.group(1) or "all"] = time.monotonic() - t0
            read = len(lines)
            time.sleep(0.01)
    print("RESULT " + json.dumps(seen))


def measure(tree: Path) -> dict[str, Any]:
    imports = {node: import_time(tree, node) for node in NODES}
    return {"import_s": {n: v[0] for n, v in imports.items()},
            "import_peak_rss_mib": {n: v[1] for n, v in imports.items()}, "ready_s": graph_ready(tree)}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--base", help="a commit to compare with, measured alternately")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args.child)
        return 0
    from bench_common import base_worktree, save_report
    with base_worktree(args.base) if args.base else contextlib.nullcontext(None) as base:
        trees = {"before": base, "after": ROOT} if base is not None else {"after": ROOT}
        report: dict[str, Any] = {"base": args.base, **{name: [] for name in trees}}
        for _ in range(args.rounds):
            for name, tree in trees.items():
                report[name].append(measure(tree))
    for name in trees:
        runs = report[name]
        imports = ", ".join(f"{n} {statistics.median(r['import_s'][n] for r in runs):.2f} s "
                            f"({max(r['import_peak_rss_mib'][n] for r in runs):.0f} MiB)" for n in NODES)
        ready = " / ".join(f"{r['ready_s'].get('all', float('nan')):.2f}" for r in runs)
        last = [max((k for k in r["ready_s"] if k != "all"), key=lambda k: r["ready_s"][k]) for r in runs]
        print(f"{name:6s} import (median of {len(runs)}; peak RSS): {imports}")
        print(f"{name:6s} all nodes ready (s, round by round): {ready}; last node ready: {', '.join(last)}")
    if args.base:
        pairs = zip(report["before"], report["after"], strict=True)
        ratios = [b["ready_s"]["all"] / a["ready_s"]["all"] for b, a in pairs
                  if "all" in a["ready_s"] and "all" in b["ready_s"]]
        print("all nodes ready, before / after per round: " + ", ".join(f"×{x:.2f}" for x in ratios))
        report["ready_ratio"] = ratios
    report["when"] = time.strftime("%Y-%m-%d %H:%M")
    save_report(report, str(args.json) if args.json else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
