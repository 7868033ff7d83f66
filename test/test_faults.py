"""Faults under ``run_twin.py --respawn``: kill -9 of any node is detected, the node restarts and
the graph publishes again; the recording survives (the killed bag recovers, the respawned
recorder continues in a new bag). The recovery times are printed (a figure, not a pass mark:
timing belongs to benchmarks, `make bench-faults`); the test requires recovery within 30 s, a liveness
bound (a rare discovery stall of >10 s was seen once in a full-suite run)."""

from __future__ import annotations

import os
import re
import signal
import statistics
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from fish_twin.bag.recover import recover_bag
from fish_twin.client import TwinClient, TwinError
from fish_twin.nodes.qos import reliable_qos

from .graph_process import alive, running_graph
from .ros_helpers import header_stamp_ns, private_domain, until_done_or_stalled

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]


def shm_mapped(pid: int) -> bool:
    """Whether the process maps a Fast DDS shared-memory segment or port."""
    with open(f"/proc/{pid}/maps") as fh:
        return any("/dev/shm/fast" in line for line in fh)


def test_kill_9_and_respawn(tmp_path: Path, monkeypatch) -> None:
    domain, bag = private_domain(), tmp_path / "bag"
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    recoveries: list[float] = []
    with running_graph(domain, "--respawn", "--record", str(bag)) as graph, TwinClient() as twin:
        # (arrival, stamp) of motor/state, wall clock. Taken serialized, the stamp read from the CDR
        # header: deserializing 1 kHz in Python here kept a clean CI run's reader seconds behind (its
        # "recoveries" grew 5, 5, 7, 17 s, then none in 30 s).
        arrivals: list[tuple[float, float]] = []
        twin.node.create_subscription(JointState, "/fish/motor/state", lambda data: arrivals.append(
            (time.time(), header_stamp_ns(data) * 1e-9)), reliable_qos(), raw=True)
        twin.wait_until_ready(60)
        twin.wait_for_stats(count=1, timeout_s=60)
        victims = ["tail_dynamics", "motor_power", "reel_commander", "tail_dynamics", "tail_dynamics",
                   "stiffness_tuner", "bag_recorder"]
        killed_recorder_at = 0.0
        for name in victims:
            pid = graph.pids[name][-1]
            starts = len(graph.pids[name])
            if starts == 1:
                assert shm_mapped(pid), name        # a first start maps Fast DDS shared memory
            t_kill = time.time()
            os.kill(pid, signal.SIGKILL)
            if name == "bag_recorder":
                killed_recorder_at = t_kill
            assert twin.spin_until(lambda n=name, s=starts: len(graph.pids[n]) > s, 10), graph.output()
            new_pid = graph.pids[name][-1]
            assert new_pid != pid and not alive(pid)
            if name in ("tail_dynamics", "motor_power", "reel_commander"):
                # The chain publishes again: motor/state for a command stamped after the kill.
                # Nothing arrives while the chain is down: up to 30 s without one (the respawn), and as
                # long as this reader catches up after it (a 5 s bound failed a clean Kilted run at once).
                assert until_done_or_stalled(
                    twin.spin_until, lambda t=t_kill: bool(arrivals) and arrivals[-1][1] > t + 0.05,
                    lambda: len(arrivals), stall_s=30.0), (name, recoveries, graph.output()[-3000:])
                # By the stamp: the first command the chain handled after the kill was sent then (the
                # arrival here adds this reader's own lag).
                first = next(stamp for _, stamp in arrivals if stamp > t_kill + 0.05)
                restart = re.findall(rf"\[run_twin\] started {name} \(pid {new_pid}\), without shared memory",
                                     graph.output())
                assert restart
                # The replacement keeps off the shared memory the killed node may have left mid-push.
                assert not shm_mapped(new_pid), name
                recoveries.append(first - t_kill)
            elif name == "stiffness_tuner":
                # The restarted tuner gets the latched statistics again and answers.
                errors: list[str] = []

                def tuned(errors: list[str] = errors, t_kill: float = t_kill) -> bool:
                    try:
                        return twin.tune(timeout_s=5)["aes_stiffness_optimal"] > 0
                    except TwinError as exc:
                        errors.append(f"{time.time() - t_kill:.1f} s: {exc}")
                        return False
                assert twin.spin_until(tuned, 30), (errors, [line for line in graph.output().splitlines()
                                                             if "stiffness_tuner" in line][-20:])
        # The respawned recorder discovers the graph and records (its diagnostics count per topic).
        def recorded_commands() -> int:
            fresh = [v for stamp, _, v in twin.node_status("bag_recorder") if stamp > killed_recorder_at]
            return int(fresh[-1].get("count /fish/reel/command", 0)) if fresh else 0
        assert twin.spin_until(lambda: recorded_commands() > 1000, 60), \
            (recorded_commands(), twin.node_status("bag_recorder")[-3:], killed_recorder_at,
             [line for line in graph.output().splitlines() if "bag_recorder" in line])
        # The client leaves before the graph stops: destroying its publishers while the stopping nodes'
        # departures are being processed can deadlock Fast DDS 2.14 (eProsima/Fast-DDS#6502; docs/robustness.md).
        twin.close()
        assert graph.stop() == 0
    print(f"recovery after kill -9 (s): {[round(r, 2) for r in recoveries]}, "
          f"median {statistics.median(recoveries):.2f}")
    assert max(recoveries) < 30.0, recoveries
    # The killed recording recovers; the respawned recorder's bag is complete.
    summary = recover_bag(bag)
    assert summary["messages"] > 1000
    assert "exists: recording into" in graph.output()
    # A respawned recorder that Fast DDS left deaf after the kill stops itself (its watchdog) and
    # the next one continues in DIR.2, …: the newest part is the complete one.
    parts = sorted(tmp_path.glob("bag.*"), key=lambda p: int(p.name.split(".")[1]))
    assert parts and (len(parts) == 1 or "bag_recorder deaf: stopping" in graph.output()), parts
    with AnyReader([parts[-1]]) as reader:
        assert sum(c.msgcount for c in reader.connections if c.topic == "/fish/reel/command") > 1000
