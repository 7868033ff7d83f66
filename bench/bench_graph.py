"""Benchmark of the live graph (issue: the live twin), side by side in one run.

1. Wall mode, 1 kHz commands for --seconds (default 30) at each command burst (1 = every command
   on its own; larger bursts trade latency for subscriber CPU): delivery along the graph (the
   nodes' own counters, printed when they stop after the graph has drained), latency from the
   command stamp to motor/power (measured by motor_power when it publishes, reported per 1 s),
   and CPU per node from /proc over the window. This process subscribes to nothing at 1 kHz.
2. Sim mode: the highest real-time factor the graph sustains without loss over a 10 s (wall)
   run: no gap in the command stream at tail_dynamics or in the tail states at motor_power from
   their first message on, and both handled the commander's last command (checked after the
   commander stops). Commands sent before tail_dynamics' subscription matched are reported.
3. A bare rclpy subscriber at 1 kHz in the same run: the floor one ROS 2 wake-up per message
   costs on this machine, to read the per-node CPU against.

Usage: python bench/bench_graph.py [--seconds 30] [--bursts 1,5] [--rtf 2,5,10] [--json FILE]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import time
from typing import Any

from bench_common import cpu_seconds, running_graph, save_report

from fish_twin.client import TwinClient
from fish_twin.runtime.discovery import use_fast_discovery
from fish_twin.runtime.domains import claim_domain


def status_value(twin: TwinClient, node: str, key: str) -> int:
    entries = twin.node_status(node)
    return int(entries[-1][2][key]) if entries else 0


def final_counts(out: str) -> dict[str, Any]:
    """Counters (and the last stamp handled, absolute s) the nodes print when they stop."""
    def grab(pattern: str, cast: Any = int) -> Any:
        m = re.search(pattern, out)
        return cast(m.group(1)) if m else -1
    return {"sent": grab(r"reel_commander sent (\d+) commands"),
            "sent_last_s": grab(r"reel_commander sent \d+ commands, last stamp ([\d.]+) s", float),
            "tail": grab(r"tail_dynamics accepted (\d+) commands"),
            "tail_missing": grab(r"tail_dynamics accepted \d+ commands, (\d+) missing"),
            "tail_last_s": grab(r"tail_dynamics accepted .*, last stamp ([\d.]+) s", float),
            "motor": grab(r"motor_power published (\d+) samples"),
            "motor_missing": grab(r"motor_power published \d+ samples, (\d+) tail states missing"),
            "motor_last_s": grab(r"motor_power published .*; last stamp ([\d.]+) s", float)}


def stop_and_count(graph: Any, twin: TwinClient, drain_s: float) -> dict[str, Any]:
    """Stop the commander, let the graph drain, stop the graph; the nodes' final counters."""
    try:
        os.kill(graph.pids["reel_commander"][-1], 2)
    except ProcessLookupError:
        pass                                                   # it died: its counts are missing
    graph.wait_for_line(r"reel_commander sent \d+ commands", 10)
    twin.spin_until(lambda: False, drain_s)
    graph.stop()
    return final_counts(graph.output())


def start_domain() -> int:
    domain = claim_domain(10, 101).domain
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return domain


def wall_run(seconds: float, burst: int) -> dict[str, Any]:
    domain = start_domain()
    with running_graph(domain, "--param", f"reel_commander:burst:={burst}") as graph, TwinClient() as twin:
        twin.wait_until_ready(60)
        twin.wait_for_stats(count=1, timeout_s=60)
        pids = {name: p[-1] for name, p in graph.pids.items()}
        c0 = {n: cpu_seconds(p) for n, p in pids.items()}
        t0 = time.monotonic()
        sent0 = status_value(twin, "reel_commander", "commands_sent")
        n_diag = len(twin.node_status("motor_power"))
        twin.spin_until(lambda: time.monotonic() > t0 + seconds, seconds + 10)
        elapsed = time.monotonic() - t0
        cpu = {n: (cpu_seconds(p) - c0[n]) / elapsed for n, p in pids.items()}
        rate = (status_value(twin, "reel_commander", "commands_sent") - sent0) / elapsed
        reports = [v for _, _, v in twin.node_status("motor_power")[n_diag:] if "latency_p99_ms" in v]
        counts = stop_and_count(graph, twin, 2.0)
    return {
        "burst": burst, "seconds": elapsed, "commands_rate_hz": rate, **counts,
        # Delivered = received / (received + gaps in the stamp sequence), from each node's first message.
        "delivered_tail": counts["tail"] / (counts["tail"] + counts["tail_missing"]),
        "delivered_motor": counts["motor"] / (counts["motor"] + counts["motor_missing"]),
        "latency_p50_ms": statistics.median(float(v["latency_p50_ms"]) for v in reports),
        "latency_p99_ms_median_of_1s": statistics.median(float(v["latency_p99_ms"]) for v in reports),
        "latency_p99_ms_worst_1s": max(float(v["latency_p99_ms"]) for v in reports),
        "latency_max_ms": max(float(v["latency_max_ms"]) for v in reports),
        "cpu_per_node": cpu, "cpu_graph_total": sum(cpu.values()),
    }


def sim_run(rtf: float, seconds: float = 10.0) -> dict[str, Any]:
    domain = start_domain()
    with running_graph(domain, "--sim", "--real-time-factor", str(rtf)) as graph, TwinClient() as twin:
        twin.wait_until_ready(60)
        assert graph.wait_for_line(r"all nodes ready", 60)
        t0 = time.monotonic()
        twin.spin_until(lambda: time.monotonic() > t0 + seconds, seconds + 10)
        counts = stop_and_count(graph, twin, 3.0)
    # Sustained without loss: no gap in either stream from its first message on, and both nodes
    # handled the commander's last command (nothing left behind or dropped at the end). Commands
    # sent before tail_dynamics' subscription matched (start-up) are reported, not counted as loss.
    drained = all(abs(counts[k] - counts["sent_last_s"]) < 5e-4 for k in ("tail_last_s", "motor_last_s"))
    lossless = counts["tail_missing"] == 0 == counts["motor_missing"] and drained and counts["tail"] > 0
    return {"rtf": rtf, **counts, "lossless": lossless, "drained": drained,
            "startup_commands": counts["sent"] - counts["tail"] - counts["tail_missing"],
            "sim_seconds": counts["sent"] / 1000.0}


def bare_subscriber_floor(seconds: float = 8.0) -> float:
    """CPU of a do-nothing rclpy subscriber receiving 1 kHz JointState (the ROS floor)."""
    import subprocess
    domain = claim_domain(10, 101).domain
    code_pub = ("import rclpy,time;from rclpy.node import Node;from sensor_msgs.msg import JointState\n"
                "rclpy.init();n=Node('p');p=n.create_publisher(JointState,'x',100);m=JointState();m.name=['a']\n"
                "m.position=[1.0]\nt=time.monotonic()\nwhile True:\n t+=0.001;time.sleep(max(0,t-time.monotonic()))"
                ";p.publish(m)")
    code_sub = ("import rclpy;from rclpy.node import Node;from sensor_msgs.msg import JointState\n"
                "rclpy.init();n=Node('s');n.create_subscription(JointState,'x',lambda m:None,100);rclpy.spin(n)")
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    use_fast_discovery(env)         # the same transport as the graph's nodes
    procs = [subprocess.Popen([sys.executable, "-c", c], env=env, stderr=subprocess.DEVNULL) for c in (code_pub,
                                                                                                       code_sub)]
    try:
        time.sleep(3.0)
        c0, t0 = cpu_seconds(procs[1].pid), time.monotonic()
        time.sleep(seconds)
        return (cpu_seconds(procs[1].pid) - c0) / (time.monotonic() - t0)
    finally:
        for p in procs:
            p.kill()
            p.wait()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--bursts", default="1,2,5")
    ap.add_argument("--rtf", default="2,3,5")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    report: dict[str, Any] = {"bare_subscriber_cpu_1khz": bare_subscriber_floor()}
    print(f"bare rclpy subscriber at 1 kHz: {100 * report['bare_subscriber_cpu_1khz']:.0f} % of a core")
    report["wall"] = []
    for burst in (int(b) for b in args.bursts.split(",")):
        r = wall_run(args.seconds, burst)
        report["wall"].append(r)
        cpu = ", ".join(f"{k} {100 * v:.0f}%" for k, v in r["cpu_per_node"].items())
        print(f"burst {burst}: {r['commands_rate_hz']:.1f} Hz commands; delivered: reel/command "
              f"{100 * r['delivered_tail']:.3f} %, tail/joint_states {100 * r['delivered_motor']:.3f} %"
              f" ({r['sent']} commands); latency p50 {r['latency_p50_ms']:.2f} ms,"
              f" p99 {r['latency_p99_ms_median_of_1s']:.2f}"
              f" ms (worst 1 s: {r['latency_p99_ms_worst_1s']:.2f}), max {r['latency_max_ms']:.1f} ms;"
              f" CPU {cpu}; graph total {100 * r['cpu_graph_total']:.0f}%")
    report["sim"] = []
    for rtf in (float(x) for x in args.rtf.split(",")):
        r = sim_run(rtf)
        report["sim"].append(r)
        print(f"sim x{rtf:g}: {r['sent']} commands, tail {r['tail']} (missing {r['tail_missing']}), "
              f"motor {r['motor']} (missing {r['motor_missing']}), last command handled by both: "
              f"{'yes' if r['drained'] else 'NO'}"
              + ("" if r["drained"] else f" (last stamps: commander {r['sent_last_s']}, tail_dynamics "
                                         f"{r['tail_last_s']}, motor_power {r['motor_last_s']} s)")
              + f"; {r['startup_commands']} sent before tail_dynamics matched"
              f" -> {'lossless' if r['lossless'] else 'LOSS'}")
    ok = [r["rtf"] for r in report["sim"] if r["lossless"]]
    report["max_lossless_rtf"] = max(ok) if ok else None
    print(f"highest lossless real-time factor tried: {report['max_lossless_rtf']}")
    save_report(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
