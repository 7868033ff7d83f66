"""Beside the controllers that exist: the graph driven by plain-rclpy publishers the way real ones publish.

- Stamped with the wall clock at publish time (angles on the controller's tick schedule), best
  effort, under CPU load: the live statistics are the offline steady state, a reliable
  subscriber on the twin's output gets every message, and /diagnostics reports rate and jitter.
- A degraded stream (5 % dropped, 1 % repeated, bursts of 20 late commands, a 4 → 6 Hz step).
- An incompatible QoS pair is an ERROR in /diagnostics within 2 s; a stale tune is refused.
"""

from __future__ import annotations

import itertools
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fish_twin.client import TwinClient, TwinError
from fish_twin.interfaces import set_stamp
from fish_twin.live.power_window import PowerStats
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import VarianceQuadratic, aes_stiffness, pes_stiffness
from fish_twin.nodes.qos import latched_qos, reliable_qos
from fish_twin.nodes.telemetry.stream import StreamMonitor

from .graph_process import alive, running_graph
from .ros_helpers import header_stamp_ns, pace, ros_context, spin_until, until_done_or_stalled

pytestmark = [pytest.mark.ros, pytest.mark.timeout(200)]


def graph_args(params: FishParams) -> list[str]:
    k2 = float(pes_stiffness(params, 0.8e-3))
    return ["--no-commander", "--param", f"tail_dynamics:pes_stiffness:={k2}", "--param",
            f"motor_power:pes_stiffness:={k2}", "--param", "motor_power:aes_thickness_mm:=0.4",
            "--param", "stiffness_tuner:stats_timeout_s:=1.0"]


def offline(params: FishParams, f_hz: float) -> tuple[float, float, float]:
    """(mean P_m [W], var P_m [W²], κ1* unclipped [N m]) at 0.8 mm PES, 0.4 mm AES."""
    k2, k1 = float(pes_stiffness(params, 0.8e-3)), float(aes_stiffness(params, 0.4e-3))
    a, b = periodic_steady_state(params, f_hz, k2).power_split()
    quad = VarianceQuadratic.from_samples(a[0], b[0])
    return float((a[0] + k1 * b[0]).mean()), float(quad.variance(k1)), float(quad.unconstrained_optimum)


def assert_windows_match(params: FishParams, windows: list[PowerStats], f_hz: float, least: int = 2) -> None:
    mean, var, kappa = offline(params, f_hz)
    assert len(windows) >= least
    for w in windows:
        assert w.power_mean == pytest.approx(mean, rel=0.02), w
        assert w.power_var == pytest.approx(var, rel=0.02), w
        assert -w.ab_cov / w.b_var == pytest.approx(kappa, rel=0.01), w


class Peer:
    """A plain-rclpy controller node spun in a background thread: a command publisher, a reliable
    subscriber on tail/joint_states, all power statistics windows."""

    def __init__(self, context, qos) -> None:
        self.node = Node("controller", context=context)
        self.pub = self.node.create_publisher(JointState, "/fish/reel/command", qos)
        self.tail_states = 0
        self.first_tail_stamp_ns = 0              # stamp of the first tail state received
        self.tail_states_lost = 0                 # reported lost by DDS (the writer gave them up)
        self.windows: list[PowerStats] = []
        self.sent_stamps_ns: list[int] = []
        # Counted serialized: deserializing each in Python, beside the publishing loop and a CPU hog,
        # kept this reader so far behind that the writer's history overwrote states (a clean CI run:
        # 8956 of 17700 got, 3338 reported lost).
        self.node.create_subscription(JointState, "/fish/tail/joint_states", self._on_tail, reliable_qos(),
                                      event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_lost), raw=True)
        self.node.create_subscription(Float64MultiArray, "/fish/motor/power_stats", self._on_stats,
                                      latched_qos(depth=100))
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except ExternalShutdownException:       # the context ended under it: the test is over
            pass

    def _on_tail(self, data: bytes) -> None:
        if not self.tail_states:
            self.first_tail_stamp_ns = header_stamp_ns(data)
        self.tail_states += 1

    def _on_lost(self, event) -> None:
        self.tail_states_lost = event.total_count

    def _on_stats(self, msg: Float64MultiArray) -> None:
        self.windows.append(PowerStats.from_list(list(msg.data)))

    def start(self) -> None:
        self._thread.start()

    def send(self, phi: float, omega: float, stamp_ns: int | None = None) -> None:
        msg = JointState(name=["motor"], position=[phi % (2 * math.pi)], velocity=[omega])
        if stamp_ns is None:
            msg.header.stamp = self.node.get_clock().now().to_msg()      # stamped at publish time
        else:
            set_stamp(msg.header.stamp, stamp_ns)
        self.sent_stamps_ns.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        self.pub.publish(msg)


def steady(peer: Peer, settle_s: float = 2.0, timeout_s: float = 0.5) -> list[PowerStats]:
    """The windows that start ``settle_s`` after the first command, or after a pause in the
    commands longer than tail_dynamics' ``command_timeout_s`` (the tail restarted from rest)."""
    stamps = list(peer.sent_stamps_ns)
    if not stamps:
        return []
    starts = [stamps[0]] + [b for a, b in itertools.pairwise(stamps) if b - a > timeout_s * 1e9 * 0.9]
    def settled(t: float) -> bool:        # (a restart inside a window drops it: only the one before counts)
        return t >= max((s * 1e-9 for s in starts if s * 1e-9 <= t), default=math.inf) + settle_s
    return [w for w in list(peer.windows) if settled(w.window_start_s)]


def behind_s(stamps_ns: list[int], rate_hz: float, last: int = 512) -> float:
    """How far [s] a publish-time-stamping loop was behind its schedule (k / rate_hz from its
    least lag) over its ``last`` sends: the median lag."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    lag = (stamps - stamps[0]) * 1e-9 - np.arange(stamps.size) / rate_hz
    return float(np.median(lag[-last:]) - lag.min())


def cpu_load() -> subprocess.Popen[bytes]:
    """One busy process (a core of the 2-core machine), ended by PID by the caller."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def test_publish_time_stamps_best_effort_under_load(params: FishParams, domain: int, tmp_path: Path) -> None:
    rate, f_hz, seconds, longest = 500.0, 6.0, 9.0, 20.0
    omega = 2 * math.pi * f_hz
    burner = cpu_load()
    try:
        with running_graph(domain, *graph_args(params)) as graph, TwinClient() as twin, \
                ros_context(domain) as (context, _, _):
            assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
            peer = Peer(context, qos_profile_sensor_data)          # best effort, as PX4-style controllers
            # Both ways discovered before the first command: every tail state is counted below, and under
            # the CPU hog the tail_dynamics -> peer match can come after the peer -> tail one (a clean CI
            # once saw 3 of 4456 states fewer; volatile states sent before that match are never seen).
            assert spin_until(peer.executor, lambda: peer.pub.get_subscription_count() > 0
                              and peer.node.count_publishers("/fish/tail/joint_states") > 0, 30)
            peer.start()
            t0 = time.monotonic()
            # 9 s, longer (up to 20 s) until 3 windows past the start came. The hog stalls this loop
            # (a CI run: 73 stalls, p99 latency 119 ms, one of 0.54 s, which restarts the tail from
            # rest); tail_dynamics fills the holes with the states the tail passed through, so the
            # statistics windows go on (before, each stall over 16 ms dropped the open window: a
            # loaded CI machine got 0 windows in 20 s).
            # It also goes on while the loop is behind its schedule over its last 512 sends: there
            # the stamps do not give the rate (see below).
            k, more = 0, True
            while k < rate * seconds or (more and k < rate * longest):
                pace(t0 + k / rate)
                peer.send(omega * k / rate, omega)
                k += 1
                if k >= rate * seconds and k % 50 == 0:
                    more = len(steady(peer)) < 3 or behind_s(peer.sent_stamps_ns, rate) >= 2.0 / rate
            n = k
            # Every tail state (one per command, and those filled into holes) taken by motor_power,
            # then a fresh report.
            def published(tail: dict[str, str]) -> int:
                return int(tail["commands_accepted"]) + int(tail["states_filled"])
            def motor_done() -> bool:
                motor, tail = twin.node_status("motor_power"), twin.node_status("tail_dynamics")
                return bool(motor and tail) and int(motor[-1][2]["samples"]) == published(
                    tail[-1][2]) and int(tail[-1][2]["commands_accepted"]) > 0.9 * n
            def last(node: str) -> dict[str, str]:
                status = twin.node_status(node)
                return status[-1][2] if status else {}
            assert twin.spin_until(motor_done, 30), \
                (f"sent {len(peer.sent_stamps_ns)}; tail_dynamics {last('tail_dynamics')}; "
                 f"motor_power {last('motor_power')}")
            twin.spin_until(lambda: False, 2.5)          # drain the queued reports, get a fresh one
            motor = twin.node_status("motor_power")[-1][2]
            assert len(steady(peer)) >= 3, (len(peer.windows), motor)
            values = twin.node_status("tail_dynamics")[-1][2]
            assert int(values["integrator_restarts_nan"]) == 0
            # The reported jitter is what the publisher did: the robust spread of its last 512
            # stamp steps (1.4826 MAD / √2, a stall's backlog left out), the same statistic on the
            # stamps it sent (a message lost on the way moves the window by one: agreement to 25 %).
            sent = StreamMonitor()
            for ns in peer.sent_stamps_ns:
                sent.add(ns * 1e-9)
            reported = float(values["stamp_jitter_s"])
            print(f"stamp jitter: reported {reported:.3g} s, publisher's {sent.jitter_s:.3g} s, "
                  f"the drive estimator's noise {float(values['stamp_noise_model_s']):.3g} s; "
                  f"{sent.catch_up} commands sent as a stalled loop's backlog; "
                  f"rate {float(values['command_rate_hz']):.1f} Hz, missing {values['commands_missing']}; "
                  f"{len(peer.windows)} windows, {motor['window_restarts_at_gaps']} restarts at gaps, "
                  f"{values['states_filled']} states filled")
            assert reported == pytest.approx(sent.jitter_s, rel=0.25), (reported, sent.jitter_s)
            assert float(values["stamp_noise_model_s"]) > 0.0
            # The rate, where the loop was within two periods of its schedule over its last 512 sends:
            # the publisher's (a CI run once saw a 0.54 s stall: its 270-command backlog, 50 µs apart,
            # read as 610 Hz and 8912 missing), and what the same stamps give the stream monitor here.
            # Where the hog keeps the loop behind for a whole window, the stamps do not give the
            # schedule (docs/robustness.md): a run that ended 1.1 s behind read 1498 Hz. test_stream.py
            # replays recorded runs of this loop; this one's stamps are saved for that.
            stamps = np.asarray(peer.sent_stamps_ns, dtype=np.int64)
            np.save(tmp_path / "sent_stamps_ns.npy", stamps)
            replayed = StreamMonitor()              # as tail_dynamics: afresh after a hold (a pause over 0.5 s)
            for a, b in itertools.pairwise([stamps[0], *stamps]):
                if b - a > 0.5e9:
                    replayed.reset()
                replayed.add((b - stamps[0]) * 1e-9)
            behind = behind_s(peer.sent_stamps_ns, rate)
            reported_rate = float(values["command_rate_hz"])
            lost = len(peer.sent_stamps_ns) - int(values["commands_accepted"])
            print(f"rate {reported_rate:.1f} Hz, {replayed.rate_hz:.1f} Hz from the stamps sent; {n} sent, "
                  f"{behind * 1e3:.1f} ms behind over the last 512; {lost} lost on the way; stamps in {tmp_path}")
            if behind < 2.0 / rate:
                assert reported_rate == pytest.approx(rate, rel=0.05)
                if lost == 0:
                    assert reported_rate == pytest.approx(replayed.rate_hz, rel=0.01)
            assert int(values["commands_missing"]) <= lost + sent.missing + 0.01 * n
            # Every state tail_dynamics published from the first one this reliable subscriber got reached it.
            # Under the hog, tail_dynamics' writer can match this reader after the reader saw the writer
            # (a clean CI run: 4489 of 4490, none reported lost): volatile states sent before that are not
            # its to get, at most one per command sent before the first state it got. (Locally 0 in 15 runs
            # and 18 in one, where tail_dynamics' own reader had matched the commands late: 4704 of 4704.)
            # It takes each in Python beside the loop and the hog, and can be seconds behind its DDS reader:
            # waited for while it catches up.
            at_check, t_check = peer.tail_states, time.monotonic()
            early = sum(1 for stamp in peer.sent_stamps_ns if stamp < peer.first_tail_stamp_ns)
            assert until_done_or_stalled(twin.spin_until, lambda: peer.tail_states >= published(
                last("tail_dynamics")) - early, lambda: peer.tail_states), (
                peer.tail_states, early, f"{peer.tail_states_lost} reported lost", last("tail_dynamics"))
            assert peer.tail_states <= published(last("tail_dynamics"))
            print(f"tail states here: {at_check} of {published(last('tail_dynamics'))} at the check, "
                  f"{peer.tail_states} {time.monotonic() - t_check:.1f} s later; {early} commands sent before "
                  "the first state it got")
            assert int(values["commands_accepted"]) > 0.95 * n
            assert_windows_match(params, steady(peer), f_hz, least=3)
            peer.executor.shutdown()
            assert all(alive(p[-1]) for p in graph.pids.values())
    finally:
        os.kill(burner.pid, signal.SIGKILL)
        burner.wait()


def test_degraded_stream_incompatible_qos_and_stale_tune(params: FishParams, domain: int) -> None:
    # Tick-schedule stamps with ±0.3 ms jitter, reliable; 5 % dropped, 1 % sent twice, every 1.5 s
    # a burst of 20 commands held back and sent at once; 4 Hz, then 6 Hz from t = 4 s.
    rng = random.Random(11)
    rate = 1000.0
    with running_graph(domain, *graph_args(params)) as graph, TwinClient() as twin, \
            ros_context(domain) as (context, _, _):
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        peer = Peer(context, reliable_qos())
        assert spin_until(peer.executor, lambda: peer.pub.get_subscription_count() > 0, 30)
        peer.start()
        origin = time.time_ns()
        t0 = time.monotonic()
        phi, held = 0.0, []
        for k in range(10_000):
            t = k / rate
            omega = 2 * math.pi * (4.0 if t < 4.0 else 6.0)
            phi += omega / rate
            stamp = origin + round((t + rng.uniform(-3e-4, 3e-4)) * 1e9)
            u = rng.random()
            if u < 0.05:
                continue
            if k % 1500 < 20:
                held.append((phi, omega, stamp))
                continue
            for args in held:
                peer.send(*args)
            held.clear()
            pace(t0 + t)
            peer.send(phi, omega, stamp)
            if u > 0.99:
                peer.send(phi, omega, stamp)
        step_end = origin * 1e-9 + 5.0
        assert twin.spin_until(lambda: len([w for w in peer.windows if w.window_start_s > step_end]) >= 3, 20)
        assert_windows_match(params, [w for w in peer.windows if w.window_start_s > step_end], 6.0)
        twin.spin_until(lambda: False, 2.5)
        status = twin.node_status("tail_dynamics")[-1][2]
        assert int(status["duplicates"]) > 0 and int(status["integrator_restarts_nan"]) == 0

        # An incompatible pair: a transient-local reader of the volatile tail/joint_states.
        t_bad = time.monotonic()
        # Its own incompatible-QoS callback: rclpy's default one calls the deprecated logger.warn
        # (a DeprecationWarning in every Kilted run).
        peer.node.create_subscription(JointState, "/fish/tail/joint_states", lambda _: None, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL),
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=lambda _: None))

        def qos_error() -> bool:
            for _stamp, level, values in twin.node_status("tail_dynamics"):
                if level == 2 and any(k.startswith("qos_incompatible /fish/tail/joint_states (publisher)")
                                      and v.startswith("DURABILITY") for k, v in values.items()):
                    return True
            return False
        assert twin.spin_until(qos_error, 10)
        assert time.monotonic() - t_bad < 2.0          # the ERROR is published at once, on the event

        # The stream has stopped: the newest statistics are soon stale and tune says so.
        twin.spin_until(lambda: False, 2.5)
        with pytest.raises(TwinError, match="stale"):
            twin.tune()
        peer.executor.shutdown()
