"""Benchmark of the bag tools (issue: bag files), side by side in one run.

1. BagWriter's sustained write rate (pre-serialized 1 kHz JointState), MCAP and sqlite3.
2. ``simulate --bag``: 60 s of the twin at 1 kHz, real-time factor.
3. ``analyze`` of that 60 s bag: wall time; and ``analyze --measured-topic /fish/motor/state`` (the
   twin's motor state read as a real fish's measured one, paired with the commands): wall time.
4. bag_recorder beside the live graph (run_twin --record) for --seconds: its CPU, and the share
   of each 1 kHz stream recorded (messages in the bag / stamps spanned between the first and the
   last recorded message).

Usage: python bench/bench_bags.py [--seconds 20] [--json FILE]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from bench_common import cpu_seconds, running_graph, save_report
from rosbags.highlevel import AnyReader

from fish_twin.bag.analyze import analyze_bag
from fish_twin.bag.measured import analyze_measured_bag
from fish_twin.bag.simulate import write_simulated_bag
from fish_twin.bag.writer import BagWriter, typestore
from fish_twin.model.params import load_params
from fish_twin.runtime.domains import claim_domain


def write_rate(tmp: Path, storage: str, n: int = 200_000) -> float:
    ts = typestore()
    js, header, time_t = (ts.types[k] for k in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                                "builtin_interfaces/msg/Time"))
    data = ts.serialize_cdr(js(header=header(stamp=time_t(sec=1, nanosec=0), frame_id=""), name=["aes", "pes"],
                               position=np.ones(2), velocity=np.ones(2), effort=np.ones(2)), js.__msgtype__)
    writer = BagWriter(tmp / f"rate_{storage}", storage=storage)
    writer.add_topic("/fish/tail/joint_states", "sensor_msgs/msg/JointState")
    t0 = time.perf_counter()
    for k in range(n):
        writer.write("/fish/tail/joint_states", 10**18 + k * 1_000_000, data)
    writer.close()
    return n / (time.perf_counter() - t0)


def recorded_share(bag: Path) -> dict[str, float]:
    out: dict[str, float] = {}
    with AnyReader([bag]) as reader:
        for topic in ("/fish/reel/command", "/fish/tail/joint_states", "/fish/motor/state"):
            conns = [c for c in reader.connections if c.topic == topic]
            stamps = []
            for c, _, raw in reader.messages(connections=conns):
                st = reader.deserialize(raw, c.msgtype).header.stamp
                stamps.append(st.sec * 10**9 + st.nanosec)
            if len(stamps) > 1:
                s = np.sort(np.asarray(stamps))
                step = float(np.median(np.diff(s)))
                out[topic] = len(s) / (round((s[-1] - s[0]) / step) + 1)
    return out


def recorder_run(tmp: Path, seconds: float) -> dict[str, Any]:
    domain = claim_domain(10, 101).domain
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    bag = tmp / "live"
    with running_graph(domain, "--record", str(bag)) as graph:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        time.sleep(3.0)
        pid = graph.pids["bag_recorder"][-1]
        c0, t0 = cpu_seconds(pid), time.monotonic()
        time.sleep(seconds)
        cpu = (cpu_seconds(pid) - c0) / (time.monotonic() - t0)
        graph.stop()
    return {"recorder_cpu": cpu, "recorded_share": recorded_share(bag)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    params = load_params()
    report: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for storage in ("mcap", "sqlite3"):
            report[f"write_rate_{storage}_msg_per_s"] = write_rate(tmp, storage)
            print(f"BagWriter {storage}: {report[f'write_rate_{storage}_msg_per_s']:.0f} msg/s")
        sim = write_simulated_bag(params, tmp / "sim", frequency_hz=6.0, duration_s=60.0,
                                  aes_stiffness=params.aes_stiffness, pes_stiffness=params.pes_stiffness)
        report["simulate_60s_wall_s"] = sim.seconds_wall
        report["simulate_real_time_factor"] = sim.seconds_simulated / sim.seconds_wall
        report["simulate_messages"] = sim.messages
        print(f"simulate --bag 60 s: {sim.messages} messages in {sim.seconds_wall:.2f} s "
              f"(x{report['simulate_real_time_factor']:.1f} real time)")
        t0 = time.perf_counter()
        analysis = analyze_bag(tmp / "sim")
        report["analyze_60s_s"] = time.perf_counter() - t0
        print(f"analyze 60 s bag: {report['analyze_60s_s']:.2f} s ({analysis.summary['windows']} windows)")
        t0 = time.perf_counter()
        measured = analyze_measured_bag(tmp / "sim", measured_topic="/fish/motor/state")
        report["analyze_measured_60s_s"] = time.perf_counter() - t0
        report["analyze_measured_kappa1_rel_diff"] = (measured.summary["aes_stiffness_optimal"]
                                                      / analysis.summary["aes_stiffness_optimal"] - 1.0)
        print(f"analyze --power measured, the same bag: {report['analyze_measured_60s_s']:.2f} s "
              f"({measured.summary['windows']} windows; κ1* {report['analyze_measured_kappa1_rel_diff']:+.2e} "
              "against the twin analysis)")
        live = recorder_run(tmp, args.seconds)
        report.update(live)
        shares = ", ".join(f"{k} {100 * v:.3f} %" for k, v in live["recorded_share"].items())
        print(f"bag_recorder beside the graph ({args.seconds:g} s): CPU {100 * live['recorder_cpu']:.0f} %; "
              f"recorded {shares}")
    save_report(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
