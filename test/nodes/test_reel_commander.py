"""reel_commander in-process: M1 kinematics, continuous motor angle across a frequency change,
sim mode with /clock, reel-only output, parameter validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from fish_twin.nodes.qos import reliable_qos
from fish_twin.nodes.reel_commander import ReelCommander

from ..ros_helpers import ros_context, spin_until

pytestmark = pytest.mark.ros


def start(context, executor, **overrides):
    node = ReelCommander(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    peer = Node("probe", context=context)
    got: list[JointState] = []
    clocks: list[Clock] = []
    # Deeper than the run: a keep-last reader of depth 1000, behind the commander in this one
    # thread at 2 kHz, lost commands 4-6 at a time in 6 of 20 runs (the commander sends every
    # tick), and the grid assertion took that for the commander's; depth 20000: 10 of 10 passed.
    peer.create_subscription(JointState, "reel/command", got.append, reliable_qos(20000))
    # Reliable and deep: the ticks asserted are the publisher's (a best-effort reader of depth 10, busy
    # with 2 kHz of commands in this one thread, once lost one in a clean CI run).
    peer.create_subscription(Clock, "/clock", clocks.append, QoSProfile(depth=1000,
                                                                        reliability=ReliabilityPolicy.RELIABLE))
    executor.add_node(node)
    executor.add_node(peer)
    return node, got, clocks


def test_kinematics_and_continuity(params) -> None:
    with ros_context() as (context, executor, _):
        node, got, _ = start(context, executor, rate_hz=500.0, frequency_hz=2.0)
        assert spin_until(executor, lambda: len(got) >= 100)
        assert node.set_parameters([Parameter("frequency_hz", value=5.0)])[0].successful
        n0 = len(got)
        assert spin_until(executor, lambda: len(got) >= n0 + 100)
        t_ns = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got])
        phi = np.array([m.position[0] for m in got])
        omega = np.array([m.velocity[0] for m in got])
        reel = np.array([m.position[1] for m in got])
        assert got[0].name == ["motor", "reel"]
        a = params.transmission.eccentric_ratio
        np.testing.assert_allclose(reel, np.arcsin(a * np.sin(phi)), atol=1e-12)          # M1
        assert np.all(np.diff(t_ns) == 2_000_000)                                        # uniform 2 ms grid
        # φm advances by ω dt at every step, across the frequency change (no jump).
        step = np.angle(np.exp(1j * np.diff(phi)))
        np.testing.assert_allclose(step, omega[1:] * 2e-3, atol=1e-9)
        assert {round(w / (2 * math.pi), 9) for w in omega} == {2.0, 5.0}


def test_sim_mode_publishes_clock_faster_than_real_time() -> None:
    with ros_context() as (context, executor, _):
        # 500 Hz of sim time at 4x: 2 kHz of commands (this test's one thread also receives them).
        # No lockstep consumer: the commander paces itself at the factor alone.
        node, got, clocks = start(context, executor, clock_mode="sim", real_time_factor=4.0, rate_hz=500.0,
                                  lockstep_consumers="")
        assert spin_until(executor, lambda: len(got) >= 1000 and len(clocks) > 10, timeout_s=20), (
            f"{len(got)} commands and {len(clocks)} ticks received; the commander sent "
            f"{node._driver.sent if node._driver else 0}, {node._driver.summary() if node._driver else ''}")
        stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got])
        assert stamps[0] > 0                                          # nothing stamped 0
        assert np.all(np.diff(stamps) == 2_000_000)                   # exact 2 ms sim-time grid
        ticks = np.array([c.clock.sec * 10**9 + c.clock.nanosec for c in clocks])
        assert np.all(np.diff(ticks) > 0) and np.all(ticks % 2_000_000 == 0)
        # Every 1/clock_rate_hz of sim time, so not once per command (a count ratio of the two
        # readers measured only how far the command reader lagged: 261 ticks to 1000 commands in CI).
        assert np.all(np.diff(ticks) == 50_000_000)
        assert node._driver is not None and node._driver.achieved_factor == pytest.approx(4.0, rel=0.3)


def test_reel_only_and_parameter_validation() -> None:
    with ros_context() as (context, executor, _):
        node, got, _ = start(context, executor, joints="reel", rate_hz=200.0)
        assert spin_until(executor, lambda: len(got) >= 5)
        assert got[-1].name == ["reel"] and len(got[-1].velocity) == 1
        for name, value in (("frequency_hz", 50.0), ("frequency_hz", -1.0), ("rate_hz", 0.0),
                            ("joints", "elbow"), ("frequency_hz", "fast")):
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful, (name, value)
        assert node.get_parameter("frequency_hz").value == 6.0
        assert node.diagnostics.refused["parameter"] == 5


@pytest.mark.parametrize("name", ["clock_mode", "start_phase"])
def test_read_only_parameters(name: str) -> None:
    with ros_context() as (context, executor, _):
        node, *_ = start(context, executor)
        value = "sim" if name == "clock_mode" else 1.0
        assert not node.set_parameters([Parameter(name, value=value)])[0].successful


def test_an_integer_for_a_double_parameter_is_taken_as_a_double() -> None:
    # `-p rate_hz:=500` arrives as an INTEGER parameter; rclpy alone refuses it for a double.
    with ros_context() as (context, executor, _):
        node, got, _ = start(context, executor, rate_hz=500, frequency_hz=3)
        assert node.param("rate_hz") == 500.0 and isinstance(node.param("rate_hz"), float)
        assert spin_until(executor, lambda: len(got) >= 20)
        node.destroy_node()


def test_a_frequency_profile_ramps_and_steps_with_a_continuous_angle() -> None:
    with ros_context() as (context, executor, _):
        node, got, _ = start(context, executor, rate_hz=1000.0, frequency_profile="0:2,0.1:4,0.2:4,0.2:1")
        assert spin_until(executor, lambda: len(got) >= 400)
        t_ns = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got])
        t = (t_ns - node._t_ref_ns) * 1e-9          # the profile's clock (the probe may miss the first)
        f = np.array([m.velocity[0] for m in got]) / (2 * math.pi)
        phi = np.unwrap(np.array([m.position[0] for m in got]))
        ramp, hold, after = t < 0.1 - 1e-6, (t > 0.1) & (t < 0.2 - 1e-6), t >= 0.2
        np.testing.assert_allclose(f[ramp], 2.0 + 20.0 * t[ramp], rtol=1e-9)
        assert np.all(f[hold] == pytest.approx(4.0)) and np.all(f[after] == pytest.approx(1.0))
        # φm is the integral of 2π f: the trapezoid rule is exact on the ramp and the holds
        steps, trapezoid = np.diff(phi), np.pi * (f[1:] + f[:-1]) * np.diff(t)
        away_from_step = np.abs(t[1:] - 0.2) > 1.5e-3
        np.testing.assert_allclose(steps[away_from_step], trapezoid[away_from_step], atol=1e-9)
        assert not node.set_parameters([Parameter("frequency_profile", value="1:2,0:3")])[0].successful
        node.destroy_node()


def test_a_stall_over_200_commands_restarts_the_grid_and_is_counted() -> None:
    # Wall mode, driven by hand: up to 200 late ticks are sent at once on the grid; a longer
    # stall (a descheduled process) restarts the grid from now, counted in /diagnostics.
    with ros_context() as (context, executor, _):
        node, _, _ = start(context, executor, rate_hz=1000.0, burst=1)
        node._stop.set()                               # the wall thread stops; the test is the clock
        node._thread.join(5)
        assert not node._thread.is_alive()
        now = [node._wall.now().nanoseconds]
        node._now_ns = lambda: now[0]
        node._catch_up()                               # up to date (perhaps after a stall at start)
        sent, stalls = node.sent, node.stalls
        now[0] += 150_000_000                          # 150 ms late: the 150 ticks go out
        node._catch_up()
        assert node.sent - sent == 150 and node.stalls == stalls
        now[0] += 250_000_000                          # 250 ms: over 200, the grid restarts
        node._catch_up()
        assert node.stalls == stalls + 1 and node.last_sent_ns == now[0]
        assert node.diagnostic_report()[2]["stalls"] == stalls + 1
        node.destroy_node()


def test_the_first_command_waits_for_the_subscribers_the_graph_has() -> None:
    """``await_subscribers``: nothing is sent before that many subscriptions matched on reel/command
    (a subscriber discovered late would miss the start), then every command from the first; with
    fewer, the commander starts after ``await_timeout_s`` all the same."""
    with ros_context() as (context, executor, _):
        node = ReelCommander(context=context, parameter_overrides=[
            Parameter("rate_hz", value=500.0), Parameter("await_subscribers", value=1)])
        executor.add_node(node)
        spin_until(executor, lambda: False, timeout_s=1.0)
        assert node.sent == 0 and node.awaiting() == ["1 more subscriptions on /reel/command"]
        got: list[JointState] = []
        peer = Node("probe", context=context)
        peer.create_subscription(JointState, "reel/command", got.append, reliable_qos(20000))
        executor.add_node(peer)
        assert spin_until(executor, lambda: len(got) >= 50, timeout_s=20), node.sent
        assert node.awaiting() == []
        assert got[0].position[0] == 0.0                                   # φm at the first command
        stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got])
        assert np.all(np.diff(stamps) == 2_000_000)
        late = ReelCommander(context=context, parameter_overrides=[
            Parameter("await_subscribers", value=5), Parameter("await_timeout_s", value=0.5)])
        executor.add_node(late)
        assert spin_until(executor, lambda: late.sent > 0, timeout_s=10) and late.awaiting()
