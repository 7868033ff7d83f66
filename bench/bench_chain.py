"""The ceiling the transport puts on simulated time: the twin's lockstep message chain with no physics.

Three processes pass the sim graph's messages the way its nodes do, and nothing else:

- ``source`` (as reel_commander): every 5 ms it publishes the commands (sensor_msgs/JointState,
  joints motor and reel) that a window of 200 past the sink's last ack allows;
- ``relay`` (as tail_dynamics): drains its queue per wake-up, builds a JointState and a
  geometry_msgs/WrenchStamped per command, publishes them at the end of the burst;
- ``sink`` (as motor_power): drains the relay's JointStates, builds a JointState and two
  std_msgs/Float64 per message, publishes them at the end of the burst, then acks the newest
  stamp once (std_msgs/Header).

Same QoS (reliable, depth 5000), draining subscriptions and localhost transport profile
(shared memory + loopback UDP) as the twin. Every message is a 1 ms step of a 1 kHz stream, so
the rate reached, divided by 1000, is the real-time factor the graph could reach if its nodes
did no work of their own: the upper bound for ``run_twin.py --sim --real-time-factor max``.
Each role reports its CPU per message over the run.

Two modes, interleaved: ``messages`` (every message built and converted by rclpy) and
``packed`` (the twin's way since raw_layout.py: published as packed CDR bytes, taken serialized
and unpacked by struct).

Usage: python bench/bench_chain.py [--count N] [--repeats R] [--json FILE]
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
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from sensor_msgs.msg import JointState
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64, Header
sys.path.insert(0, {src!r})
from fish_twin.nodes.qos import reliable_qos
from fish_twin.nodes.twin_node import create_draining_subscription
from fish_twin.nodes.raw_layout import JointStateDecoder, RawLayout, joint_state_layout, wrench_layout
role, n, PACKED = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "packed"
WINDOW = 200
rclpy.init()
node = Node("bench_chain_" + role)
qos = reliable_qos()
ex = SingleThreadedExecutor(); ex.add_node(node)
span = {{"c0": None, "t0": None, "c1": None, "t1": None, "count": 0}}

def mark():
    if span["c0"] is None:
        span["c0"], span["t0"] = time.process_time(), time.perf_counter()
    span["c1"], span["t1"] = time.process_time(), time.perf_counter()
    span["count"] += 1

def report(label):
    c = span["c1"] - span["c0"]; t = span["t1"] - span["t0"]
    print(f"{{label}} {{span['count']}} {{t:.4f}} {{c:.4f}}", flush=True)

if role == "source":
    acked, sent = [0], [0]
    pub = node.create_publisher(JointState, "chain_cmd", qos)
    node.create_subscription(Header, "chain_ack", lambda m: acked.__setitem__(0, max(acked[0], m.stamp.nanosec)), qos)
    deadline = time.monotonic() + 30.0
    def matched():                  # relay subscribed, sink subscribed to the relay and acking
        return (pub.get_subscription_count() > 0 and node.count_subscribers("chain_state") > 0
                and node.count_publishers("chain_ack") > 0)
    while not matched() and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    ex.spin_once(timeout_sec=0.5)   # the relay's writer and the sink's reader match meanwhile
    cmd_raw = joint_state_layout(("motor", "reel"), "", ("position", "velocity"))
    def tick():
        limit = min(n, acked[0] + WINDOW)
        while sent[0] < limit:
            sent[0] += 1
            if PACKED:
                pub.publish(cmd_raw.pack(0, sent[0], 0.001 * sent[0], 0.002 * sent[0], 37.7, 12.0))
                mark()
                continue
            msg = JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = 0, sent[0]
            msg.name = ["motor", "reel"]
            msg.position = [0.001 * sent[0], 0.002 * sent[0]]
            msg.velocity = [37.7, 12.0]
            pub.publish(msg)
            mark()
    node.create_timer(0.005, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    while acked[0] < n and time.monotonic() < deadline + 300:
        ex.spin_once(timeout_sec=0.1)
    mark()
    report("SOURCE")
else:
    pending = []
    if role == "relay":
        state_pub = node.create_publisher(JointState, "chain_state", qos)
        wrench_pub = node.create_publisher(WrenchStamped, "chain_wrench", qos)
        state_raw, wrench_raw = joint_state_layout(("aes", "pes")), wrench_layout("tail_base")
        decode = JointStateDecoder([(("motor", "reel"), ("position", "velocity"))])
        def on_msg(cmd):
            mark()
            if PACKED:
                cmd = decode(cmd)
                sec, nsec = cmd.header.stamp.sec, cmd.header.stamp.nanosec
                pending.append((state_pub, state_raw.pack(sec, nsec, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)))
                pending.append((wrench_pub, wrench_raw.pack(sec, nsec, 0.1, 0.2, 0.0, 0.0, 0.0, 0.3)))
                return
            out = JointState()
            out.header.stamp = cmd.header.stamp
            out.name = ["aes", "pes"]
            out.position = [0.1, 0.2]
            out.velocity = [0.3, 0.4]
            out.effort = [0.5, 0.6]
            pending.append((state_pub, out))
            w = WrenchStamped()
            w.header.stamp = cmd.header.stamp
            w.header.frame_id = "tail_base"
            w.wrench.force.x, w.wrench.force.y, w.wrench.torque.z = 0.1, 0.2, 0.3
            pending.append((wrench_pub, w))
        def flush():
            for p, m in pending:
                p.publish(m)
            pending.clear()
        create_draining_subscription(node, JointState, "chain_cmd", on_msg, qos, on_drained=flush, raw=PACKED)
    else:
        out_pub = node.create_publisher(JointState, "chain_out", qos)
        power_pub = node.create_publisher(Float64, "chain_power", qos)
        energy_pub = node.create_publisher(Float64, "chain_energy", qos)
        ack_pub = node.create_publisher(Header, "chain_ack", qos)
        newest = [0]
        out_raw, float_raw = joint_state_layout(("motor",)), RawLayout(Float64, Float64(), [("data", "d")])
        decode = JointStateDecoder([(("aes", "pes"), ("position", "velocity", "effort"))])
        def on_msg(st):
            mark()
            if PACKED:
                st = decode(st)
                sec, nsec = st.header.stamp.sec, st.header.stamp.nanosec
                pending.append((out_pub, out_raw.pack(sec, nsec, 0.1, 37.7, 0.05)))
                pending.append((power_pub, float_raw.pack(1.0)))
                pending.append((energy_pub, float_raw.pack(0.01)))
                newest[0] = max(newest[0], nsec)
                return
            out = JointState()
            out.header.stamp = st.header.stamp
            out.name = ["motor"]
            out.position, out.velocity, out.effort = [0.1], [37.7], [0.05]
            pending.append((out_pub, out))
            pending.append((power_pub, Float64(data=1.0)))
            pending.append((energy_pub, Float64(data=0.01)))
            newest[0] = max(newest[0], st.header.stamp.nanosec)
        def flush():
            for p, m in pending:
                p.publish(m)
            pending.clear()
            ack = Header(); ack.stamp.nanosec = newest[0]
            ack_pub.publish(ack)
        create_draining_subscription(node, JointState, "chain_state", on_msg, qos, on_drained=flush, raw=PACKED)
    last = time.monotonic() + 60.0
    while span["count"] < n and time.monotonic() < last:
        ex.spin_once(timeout_sec=0.5)
    report(role.upper())
    time.sleep(1.0)                 # let the last ack reach the source
rclpy.try_shutdown()
'''


def one(count: int, mode: str) -> dict[str, Any]:
    """One run of the chain: per role, messages handled, wall span [s] and CPU [s] over it."""
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = dict(os.environ, ROS_DOMAIN_ID=str(claim_domain(120, 200).domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    use_fast_discovery(env)
    code = ROLE.format(src=src)
    procs = {role: subprocess.Popen([sys.executable, "-c", code, role, str(count), mode], env=env,
                                    stdout=subprocess.PIPE, text=True) for role in ("sink", "relay", "source")}
    out: dict[str, Any] = {}
    try:
        for role, proc in procs.items():
            text, _ = proc.communicate(timeout=400)
            line = next(x for x in text.splitlines() if x.startswith(role.upper()))
            handled, wall, cpu = line.split()[1:]
            out[role] = {"messages": int(handled), "wall_s": float(wall), "cpu_s": float(cpu)}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    wall = out["source"]["wall_s"]
    out["factor_at_1khz"] = count / wall / 1000.0
    out["lossless"] = out["relay"]["messages"] == out["sink"]["messages"] == count
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=30000, help="commands per run (30 s of a 1 kHz stream)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    runs = [dict(one(args.count, mode), mode=mode) for _ in range(args.repeats) for mode in ("messages", "packed")]
    for r in runs:
        wall = r["source"]["wall_s"]
        print(f"chain, no physics, {r['mode']:8s}: ×{r['factor_at_1khz']:.2f} of a 1 kHz stream, "
              f"lossless {r['lossless']}; CPU "
              + ", ".join(f"{role} {100 * r[role]['cpu_s'] / wall:.0f} % "
                          f"({1e6 * r[role]['cpu_s'] / args.count:.0f} µs/command)"
                          for role in ("source", "relay", "sink")))
    if args.json:
        save_report({"count": args.count, "runs": runs}, str(args.json))
    return 0


if __name__ == "__main__":
    sys.exit(main())
