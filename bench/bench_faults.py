"""Benchmark of the twin under faults and over time (issue: beside a real fish).

1. Recovery after kill -9 under ``--respawn``: tail_dynamics is killed --kills times; the time
   from the kill to the first motor/state for a command stamped after it; median reported.
2. Soak: the 1 kHz graph for --soak-s seconds (default 600): CPU per node, and memory (RSS) of
   each node after a 30 s warm-up and at the end, with the growth in percent.

Usage: python bench/bench_faults.py [--soak-s 600] [--kills 5] [--json FILE]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import sys
import time
from typing import Any

from bench_common import cpu_seconds, running_graph, save_report
from sensor_msgs.msg import JointState

from fish_twin.client import TwinClient
from fish_twin.nodes.qos import reliable_qos
from fish_twin.runtime.discovery import use_fast_discovery
from fish_twin.runtime.domains import claim_domain


def rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def domain_env() -> int:
    domain = claim_domain(10, 101).domain
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    use_fast_discovery(os.environ)
    return domain


def recovery(kills: int) -> list[float]:
    domain = domain_env()
    times: list[float] = []
    with running_graph(domain, "--respawn") as graph, TwinClient() as twin:
        stamps: list[tuple[float, float]] = []
        twin.node.create_subscription(JointState, "/fish/motor/state", lambda m: stamps.append(
            (time.time(), m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)), reliable_qos())
        twin.wait_until_ready(60)
        twin.wait_for_stats(count=1, timeout_s=60)
        for _ in range(kills):
            pid = graph.pids["tail_dynamics"][-1]
            t_kill = time.time()
            os.kill(pid, signal.SIGKILL)
            if not twin.spin_until(lambda t=t_kill: bool(stamps) and stamps[-1][1] > t + 0.05, 30):
                raise RuntimeError("the graph did not publish again within 30 s")
            times.append(next(a for a, s in stamps if s > t_kill + 0.05) - t_kill)
            twin.spin_until(lambda: False, 2.0)
    return times


def soak(seconds: float) -> dict[str, Any]:
    domain = domain_env()
    with running_graph(domain) as graph:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        time.sleep(30.0)                                   # warm-up: imports, caches, first windows
        pids = {name: p[-1] for name, p in graph.pids.items()}
        rss0 = {n: rss_mib(p) for n, p in pids.items()}
        c0, t0 = {n: cpu_seconds(p) for n, p in pids.items()}, time.monotonic()
        time.sleep(seconds)
        elapsed = time.monotonic() - t0
        cpu = {n: (cpu_seconds(p) - c0[n]) / elapsed for n, p in pids.items()}
        rss1 = {n: rss_mib(p) for n, p in pids.items()}
        graph.stop()
    return {"seconds": elapsed, "cpu": cpu, "cpu_total": sum(cpu.values()), "rss_start_mib": rss0,
            "rss_end_mib": rss1, "rss_growth_percent": {n: 100 * (rss1[n] / rss0[n] - 1) for n in rss0}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--soak-s", type=float, default=600.0)
    ap.add_argument("--kills", type=int, default=5)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    report: dict[str, Any] = {}
    times = recovery(args.kills)
    report["recovery_s"] = times
    report["recovery_median_s"] = statistics.median(times)
    print(f"recovery after kill -9 of tail_dynamics: {[round(t, 2) for t in times]} s, "
          f"median {report['recovery_median_s']:.2f} s")
    report["soak"] = s = soak(args.soak_s)
    print(f"soak {s['seconds']:.0f} s at 1 kHz: CPU " + ", ".join(f"{n} {100 * c:.0f}%" for n, c in s["cpu"].items())
          + f" (total {100 * s['cpu_total']:.0f}%); RSS growth "
          + ", ".join(f"{n} {s['rss_start_mib'][n]:.1f}->{s['rss_end_mib'][n]:.1f} MiB "
                      f"({s['rss_growth_percent'][n]:+.2f}%)" for n in s["cpu"]))
    save_report(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
