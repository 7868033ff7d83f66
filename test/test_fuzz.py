"""Fuzzing the running graph: 10,000 malformed commands (seeded), bad parameter sets and early
service calls. No node dies, every bad input is counted as refused, and a clean stream
afterwards gives the statistics of a graph that never saw bad input (the offline model)."""

from __future__ import annotations

import math
import random
import time

import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState

from fish_twin.client import TwinClient, TwinError
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import VarianceQuadratic
from fish_twin.nodes.qos import reliable_qos

from .graph_process import alive, running_graph
from .ros_helpers import pace, private_domain, ros_context, spin_until

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]
OMEGA = 2 * math.pi * 6.0
N_BAD = 10_000


def good(stamp_ns: int, origin_ns: int, a: float) -> JointState:
    t = (stamp_ns - origin_ns) * 1e-9
    phi = (OMEGA * t) % (2 * math.pi)
    msg = JointState(name=["motor", "reel"], position=[phi, math.asin(a * math.sin(phi))],
                     velocity=[OMEGA, OMEGA * a * math.cos(phi) / math.sqrt(1 - (a * math.sin(phi)) ** 2)])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    return msg


def malformed(rng: random.Random, last_good_ns: int) -> tuple[str, JointState]:
    """One command that no stream may accept, and why."""
    kind = rng.choice(["nan", "inf", "empty", "mismatched", "unknown", "duplicate", "zero_stamp", "backwards",
                       "jump", "speed", "reel", "angle", "no_position_velocity"])
    stamp = last_good_ns + rng.randint(1, 999_999)          # before the next good command
    msg = JointState(name=["motor"], position=[rng.uniform(0, 6)], velocity=[OMEGA])
    if kind == "nan":
        msg.position = [math.nan]
    elif kind == "inf":
        msg.velocity = [rng.choice([math.inf, -math.inf])]
    elif kind == "empty":
        msg.name, msg.position, msg.velocity = [], [], []
    elif kind == "mismatched":
        msg.position = [0.1, 0.2, 0.3][: rng.choice([2, 3])]     # (no positions at all is a velocity-only command)
    elif kind == "unknown":
        msg.name = [rng.choice(["elbow", "Motor", "reel2", ""])]
    elif kind == "duplicate":
        msg.name, msg.position, msg.velocity = ["motor", "motor"], [0.1, 0.2], [OMEGA, OMEGA]
    elif kind == "zero_stamp":
        stamp = 0
    elif kind == "backwards":
        stamp = last_good_ns - rng.randint(0, 4 * 10**8)        # (more than 0.5 s back is a controller restart)
    elif kind == "jump":
        stamp = last_good_ns + rng.randint(4000, 10**6) * 10**9
    elif kind == "speed":
        msg.velocity = [rng.choice([1, -1]) * rng.uniform(1e4, 1e12)]
    elif kind == "reel":
        msg.name, msg.position, msg.velocity = ["reel"], [rng.uniform(0.7, 100)], [0.0]
    elif kind == "angle":
        msg.position = [rng.uniform(2e6, 1e15)]
    else:
        msg.name, msg.position, msg.velocity = ["reel"], [], []
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
    return kind, msg


def refused(twin: TwinClient, node: str) -> dict[str, int]:
    status = twin.node_status(node)
    return {k: int(v) for k, v in status[-1][2].items() if k.startswith("refused_")} if status else {}


def test_graph_survives_malformed_input(params: FishParams, monkeypatch) -> None:
    domain = private_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    a = params.transmission.eccentric_ratio
    rng = random.Random(20261213)
    # A long command timeout: a stall of this process must not put the dynamics in hold (after
    # which any next command, even a bad stamp, would legitimately restart the stream).
    with running_graph(domain, "--no-commander", "--param", "tail_dynamics:command_timeout_s:=30.0") as graph, \
            TwinClient() as twin:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        pids = [p[-1] for p in graph.pids.values()]
        # Service calls before any data: clear failures.
        for call in (twin.tune, twin.apply):
            with pytest.raises(TwinError, match="no motor/power_stats"):
                call()
        # Bad parameter sets: wrong types, out of range, read-only, unknown choices.
        bad_params = [("tail_dynamics", "pes_stiffness", -1.0), ("tail_dynamics", "command_timeout_s", "x"),
                      ("motor_power", "aes_stiffness", math.nan), ("motor_power", "window_cycles", 0),
                      ("motor_power", "power_source", "oracle"), ("stiffness_tuner", "frequency_hz", 1e9),
                      ("stiffness_tuner", "objective", 3), ("tail_dynamics", "max_step_s", True)]
        for node, name, value in bad_params:
            (ok, reason), = twin.set_parameters(node, {name: value})
            assert not ok and reason, (node, name)
        with ros_context(domain) as (context, executor, _):
            peer = Node("fuzzer", context=context)
            executor.add_node(peer)
            pub = peer.create_publisher(JointState, "/fish/reel/command", reliable_qos())
            assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 30)
            origin = (time.time_ns() // 10**9) * 10**9
            stamp = origin + 10**9
            for _ in range(10):                                   # a good start: a stream to be wrong against
                pub.publish(good(stamp, origin, a))
                stamp += 1_000_000
            last_good = stamp - 1_000_000
            kinds: dict[str, int] = {}
            t0 = time.monotonic()
            for i in range(N_BAD):
                if i % 10 == 0:        # the bad input is mixed into a live stream (no hold meanwhile)
                    pub.publish(good(stamp, origin, a))
                    last_good, stamp = stamp, stamp + 1_000_000
                kind, msg = malformed(rng, last_good)
                kinds[kind] = kinds.get(kind, 0) + 1
                pub.publish(msg)
                pace(t0 + i * 1e-3)          # 1 kHz: what a loaded CI machine keeps up with
            ok = twin.spin_until(lambda: sum(refused(twin, "tail_dynamics").get(f"refused_{r}", 0) for r in (
                "non_finite", "empty", "mismatched_arrays", "unknown_joint", "duplicate_joint", "zero_stamp",
                "duplicate", "stamp_out_of_order", "stamp_jump", "out_of_range", "no_data")) >= N_BAD, 30)
            counts = refused(twin, "tail_dynamics")
            assert ok, (sorted(counts.items()), sorted(kinds.items()))
            assert counts["refused_total"] - counts.get("refused_parameter", 0) == N_BAD, (counts, kinds)
            assert counts.get("refused_parameter", 0) == 3               # the three bad tail_dynamics sets
            assert all(alive(p) for p in pids) and graph.proc.poll() is None     # no crash, no restart

            # A clean stream afterwards: the statistics of a graph that never saw bad input.
            start = stamp + 2 * 10**9
            t0 = time.monotonic()
            for k in range(5000):
                pace(t0 + k * 1e-3)
                pub.publish(good(start + k * 1_000_000, origin, a))
        stats = twin.wait_for_stats(count=1, timeout_s=30)
        traj = periodic_steady_state(params, 6.0, params.pes_stiffness)
        pa, pb = traj.power_split()
        quad = VarianceQuadratic.from_samples(pa[0], pb[0])
        k1 = params.aes_stiffness
        assert stats.power_var == pytest.approx(float(quad.variance(k1)), rel=1e-3)
        assert stats.power_mean == pytest.approx(float((pa + k1 * pb).mean()), rel=1e-3)
        assert all(alive(p) for p in pids)
        # The client leaves before the graph stops: destroying its publishers while the stopping nodes'
        # departures are being processed can deadlock Fast DDS 2.14 (eProsima/Fast-DDS#6502; docs/robustness.md).
        twin.close()
        assert graph.stop() == 0
