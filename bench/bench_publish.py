"""What one rclpy publish costs here: CPU per sensor_msgs/JointState publish, one subscriber in another process.

The sim graph's busiest node pays two publishes and one take per command; this measures the
publish alone, with the twin's transport (localhost profile: shared memory and loopback UDP),
reliable and volatile (depth 5000, as the twin's streams), in the default synchronous
publication mode, with ``RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS``, and as packed bytes
(``nodes/raw_layout.py``, what the twin's nodes publish). The publisher sends
``--count`` messages in bursts of 50 (a short sleep between bursts lets the reader keep up) and
reports its CPU and wall time per message; the subscriber drains its queue per wake-up (as the
twin's nodes do) and reports how many arrived.

Usage: python bench/bench_publish.py [--count N] [--json FILE]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from bench_common import save_report

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from fish_twin.runtime.discovery import use_fast_discovery
from fish_twin.runtime.domains import claim_domain

ROLE = r'''
import sys, time, rclpy
from rclpy.node import Node
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
sys.path.insert(0, {src!r})
from fish_twin.nodes.qos import reliable_qos
from fish_twin.nodes.twin_node import create_draining_subscription
from fish_twin.nodes.raw_layout import joint_state_layout
role, n = sys.argv[1], int(sys.argv[2])
rclpy.init()
node = Node("bench_publish_" + role)
qos = reliable_qos()
if role == "sub":
    got = [0]
    create_draining_subscription(node, JointState, "bench_publish", lambda m: got.__setitem__(0, got[0] + 1), qos)
    ex = SingleThreadedExecutor(); ex.add_node(node)
    last = time.monotonic()
    while got[0] < n and time.monotonic() - last < 5.0:
        before = got[0]
        ex.spin_once(timeout_sec=0.5)
        if got[0] != before:
            last = time.monotonic()
    print("RECEIVED", got[0], flush=True)
else:
    pub = node.create_publisher(JointState, "bench_publish", qos)
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)
    msg = JointState(name=["aes", "pes"], position=[0.1, 0.2], velocity=[0.3, 0.4], effort=[0.5, 0.6])
    layout = joint_state_layout(("aes", "pes"))
    c0, t0 = time.process_time(), time.perf_counter()
    for i in range(n):
        if role == "packed":        # the twin's way (raw_layout.py): packed bytes, no conversion
            pub.publish(layout.pack(0, i, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6))
        else:
            msg.header.stamp.nanosec = i
            pub.publish(msg)
        if i % 50 == 49:
            time.sleep(0.002)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0 - 0.002 * (n // 50)
    print(f"PUBLISHED {{1e6 * cpu / n:.1f}} {{1e6 * wall / n:.1f}}", flush=True)
    time.sleep(1.0)
rclpy.try_shutdown()
'''


def one(count: int, extra_env: dict[str, str], role: str = "pub") -> dict[str, Any]:
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = dict(os.environ, ROS_DOMAIN_ID=str(claim_domain(120, 200).domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               **extra_env)
    use_fast_discovery(env)
    code = ROLE.format(src=src)
    sub = subprocess.Popen([sys.executable, "-c", code, "sub", str(count)], env=env, stdout=subprocess.PIPE,
                           text=True)
    try:
        pub = subprocess.run([sys.executable, "-c", code, role, str(count)], env=env, capture_output=True,
                             text=True, timeout=120, check=True).stdout
        sub_out, _ = sub.communicate(timeout=60)
    finally:
        if sub.poll() is None:
            sub.kill()
    cpu, wall = (float(x) for x in next(x for x in pub.splitlines() if x.startswith("PUBLISHED")).split()[1:])
    received = int(next(x for x in sub_out.splitlines() if x.startswith("RECEIVED")).split()[1])
    return {"cpu_us": cpu, "wall_us": wall, "received": received, "sent": count}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    modes = {"synchronous (default)": ({}, "pub"),
             "asynchronous": ({"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}, "pub"),
             "packed bytes": ({}, "packed")}
    report: dict[str, Any] = {"count": args.count, "runs": {m: [] for m in modes}}
    for _ in range(args.repeats):
        for mode, (extra, role) in modes.items():          # interleaved
            report["runs"][mode].append(one(args.count, extra, role))
    for mode, runs in report["runs"].items():
        print(f"{mode:22s} CPU per publish " + ", ".join(f"{r['cpu_us']:.1f}" for r in runs) + " µs; wall "
              + ", ".join(f"{r['wall_us']:.1f}" for r in runs) + " µs; received "
              + ", ".join(f"{r['received']}/{r['sent']}" for r in runs))
    if args.json:
        save_report(report, str(args.json))
    return 0


if __name__ == "__main__":
    sys.exit(main())
