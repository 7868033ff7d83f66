"""tail_dynamics in-process: it publishes exactly what the model's per-step integrator computes,
refuses bad commands without losing its state, and validates its parameters."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import JointState

from fish_twin.interfaces import joint_pair, stamp_ns
from fish_twin.live.command import Command, CommandRejected
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.kinematics import reel_from_motor
from fish_twin.nodes import tail_dynamics
from fish_twin.nodes.messages import command_from_joint_state
from fish_twin.nodes.stamps import StampOrigin, s_to_stamp
from fish_twin.nodes.tail_dynamics import TailDynamics

from ..conftest import CONFIG
from ..ros_helpers import pace, ros_context, spin_until
from .telemetry.recorded_runs import hog_runs

pytestmark = pytest.mark.ros

OMEGA = 2 * math.pi * 6.0


def command(t: float, phase: float | None = None, speed: float | None = OMEGA) -> JointState:
    msg = JointState()
    s_to_stamp(t, msg.header.stamp)
    msg.name = ["motor"]
    msg.position = [(OMEGA * t) % (2 * math.pi) if phase is None else phase]
    msg.velocity = [] if speed is None else [speed]
    return msg


@pytest.fixture
def graph(request):
    overrides = getattr(request, "param", [])
    with ros_context() as (context, executor, _):
        node = TailDynamics(context=context, parameter_overrides=overrides)
        peer = Node("probe", context=context)
        received: list[JointState] = []
        pub = peer.create_publisher(JointState, "reel/command", 1000)
        peer.create_subscription(JointState, "tail/joint_states", received.append, 1000)
        executor.add_node(node)
        executor.add_node(peer)
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0
                          and node.count_subscribers("tail/joint_states") > 0)
        yield node, pub, received, executor


MORISON = [Parameter("params_file", value=str(CONFIG / "fish_printed_model.yaml"))]


@pytest.mark.parametrize("graph", [MORISON, []], ids=["morison", "morison_reactive (default)"], indirect=True)
def test_publishes_the_model_integration(params, morison_params, graph) -> None:
    """The node is a thin adapter: with either hydrodynamics file it publishes the model's numbers."""
    node, pub, received, executor = graph
    if node.get_parameter("params_file").value:
        params = morison_params
        assert node.fish.model.hydrodynamics.value == "morison"
    else:
        assert node.fish.model.hydrodynamics.value == "morison_reactive"
    stamps = [1.0 + k * 1e-3 for k in range(300)]
    for t in stamps:
        pub.publish(command(t))
    assert spin_until(executor, lambda: len(received) == len(stamps))
    offline = TailIntegrator(params, params.pes_stiffness)
    origin = StampOrigin()
    for t, msg in zip(stamps, received, strict=True):
        # The offline integrator gets exactly what the message carried (stamps in ns).
        sample = offline.push(Command(origin.seconds(msg.header.stamp), motor_angle=(OMEGA * t) % (2 * math.pi),
                                      motor_speed=OMEGA))
        assert msg.name == ["aes", "pes"]
        assert msg.header.stamp.sec * 1e9 + msg.header.stamp.nanosec == pytest.approx(t * 1e9, abs=1)
        assert msg.effort[0] == pytest.approx(float(sample.loads.joint_torque), rel=1e-12, abs=1e-12)
        assert msg.position[1] == pytest.approx(float(sample.loads.theta_s), rel=1e-12, abs=1e-15)


def test_bad_commands_are_refused_and_state_kept(graph) -> None:
    node, pub, received, executor = graph
    for k in range(10):
        pub.publish(command(2.0 + k * 1e-3))
    assert spin_until(executor, lambda: len(received) == 10)
    state = node._integrator.state
    bad = [command(2.0 + 9e-3, speed=float("nan")), command(2.005), command(2.02, phase=float("inf"))]
    empty = command(2.03)
    empty.name, empty.position, empty.velocity = [], [], []
    mismatched = command(2.04)
    mismatched.position = [0.1, 0.2]
    unknown = command(2.05)
    unknown.name = ["elbow"]
    for msg in [*bad, empty, mismatched, unknown]:
        pub.publish(msg)
    assert spin_until(executor, lambda: sum(node.diagnostics.refused.values()) == 6)
    assert node._integrator.state == state and len(received) == 10
    assert set(node.diagnostics.refused) == {"non_finite", "stamp_out_of_order", "empty",
                                             "mismatched_arrays", "unknown_joint"}
    pub.publish(command(2.0 + 10e-3))          # the stream continues
    assert spin_until(executor, lambda: len(received) == 11)


@pytest.mark.parametrize("graph", [[Parameter("command_timeout_s", value=0.2)]], indirect=True)
def test_a_hold_restarts_the_tail_only_after_a_gap_in_the_stamps(params, graph) -> None:
    """No command for command_timeout_s is a hold. The next command restarts the tail from rest
    only if its stamp says the stream stopped; a late stream whose stamps go on goes on."""
    node, pub, received, executor = graph
    stamps = [3.0 + k * 1e-3 for k in range(200)]
    for t in stamps[:100]:
        pub.publish(command(t))
    assert spin_until(executor, lambda: len(received) == 100)
    assert spin_until(executor, lambda: node.holding, 5)
    for t in stamps[100:]:
        pub.publish(command(t))
    # Not holding once the node has handled them: by the time their states are back here the node
    # may have been idle for command_timeout_s and be holding again (a CI run on a slow machine).
    assert spin_until(executor, lambda: node.accepted == 200) and not node.holding
    assert spin_until(executor, lambda: len(received) == 200)
    offline = TailIntegrator(params, params.pes_stiffness, max_gap_s=0.2)
    origin = StampOrigin()
    for t, msg in zip(stamps, received, strict=True):
        sample = offline.push(Command(origin.seconds(msg.header.stamp), motor_angle=(OMEGA * t) % (2 * math.pi),
                                      motor_speed=OMEGA))
        assert msg.effort[0] == pytest.approx(float(sample.loads.joint_torque), rel=1e-12, abs=1e-12)
    report = node.diagnostic_report()[2]
    assert (report["stream_restarts"], report["late_stamps_skipped"], report["drive_phase_reacquisitions"]) == (0, 0, 0)
    # A stamp 0.3 s on (over the timeout) after another hold: from rest.
    assert spin_until(executor, lambda: node.holding, 5)
    pub.publish(command(stamps[-1] + 0.3))
    assert spin_until(executor, lambda: len(received) == 201)
    t = stamps[-1] + 0.3
    fresh = offline.push(Command(origin.seconds(received[-1].header.stamp), motor_angle=(OMEGA * t) % (2 * math.pi),
                                 motor_speed=OMEGA))
    assert fresh is not None and fresh.restarted
    assert received[-1].effort[0] == pytest.approx(float(fresh.loads.joint_torque), rel=1e-12, abs=1e-12)


def test_parameters_are_validated(graph) -> None:
    node, *_ = graph
    bad = node.set_parameters([Parameter("pes_stiffness", value=-1.0)])[0]
    assert not bad.successful and "pes_stiffness" in bad.reason
    wrong_type = node.set_parameters([Parameter("command_timeout_s", value="soon")])[0]
    assert not wrong_type.successful
    assert node.get_parameter("pes_stiffness").value > 0
    good = node.set_parameters([Parameter("pes_stiffness", value=2.57)])[0]
    assert good.successful and node._integrator.pes_stiffness == 2.57


def test_command_qos_matches_best_effort_and_obeys_qos_overrides() -> None:
    # By default the command subscription is best effort (it matches best-effort and reliable
    # publishers); the standard qos_overrides parameters set it, as for every table topic.
    for overrides, expected in (([], ReliabilityPolicy.BEST_EFFORT),
                                ([Parameter("qos_overrides./reel/command.subscription.reliability",
                                            value="reliable")], ReliabilityPolicy.RELIABLE)):
        with ros_context() as (context, executor, _):
            node = TailDynamics(context=context, parameter_overrides=overrides)
            executor.add_node(node)
            infos = node.get_subscriptions_info_by_topic("/reel/command")
            assert len(infos) == 1 and infos[0].qos_profile.reliability == expected
            published = node.get_publishers_info_by_topic("/tail/joint_states")
            assert published[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE


def _run_commands(stamps: list[float]) -> tuple[list[JointState], list[WrenchStamped], bool]:
    with ros_context() as (context, executor, _):
        node = TailDynamics(context=context)
        peer = Node("probe", context=context)
        states: list[JointState] = []
        wrenches: list[WrenchStamped] = []
        pub = peer.create_publisher(JointState, "reel/command", 1000)
        peer.create_subscription(JointState, "tail/joint_states", states.append, 1000)
        peer.create_subscription(WrenchStamped, "tail/wrench", wrenches.append, 1000)
        executor.add_node(node)
        executor.add_node(peer)
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0
                          and node.count_subscribers("tail/joint_states") > 0
                          and node.count_subscribers("tail/wrench") > 0)
        for t in stamps:
            pub.publish(command(t))
        assert spin_until(executor, lambda: len(states) == len(wrenches) == len(stamps))
        return states, wrenches, node._state_raw is not None and node._wrench_raw is not None


def test_packed_and_converted_publishing_give_the_same_messages(monkeypatch) -> None:
    """Published as packed bytes (raw_layout.py) or, when a shape cannot be packed, as messages: the same."""
    stamps = [2.0 + k * 1e-3 for k in range(100)]
    packed = _run_commands(stamps)

    def refuse(*_: object, **__: object) -> None:
        raise ValueError("test: no packing")
    monkeypatch.setattr(tail_dynamics, "joint_state_layout", refuse)
    monkeypatch.setattr(tail_dynamics, "wrench_layout", refuse)
    converted = _run_commands(stamps)
    assert packed[2] and not converted[2]
    assert packed[0] == converted[0]
    assert packed[1] == converted[1]
    assert packed[1][5].header.frame_id == "tail_base" and packed[1][5].wrench.torque.z != 0.0


@pytest.mark.parametrize("speed", [OMEGA, None], ids=["with_speed", "angles_alone"])
def test_jittery_stamps_are_reported_and_a_stream_without_speed_is_told_to_send_it(graph, speed) -> None:
    """A recorded controller's last 1000 stamps beside a CPU hog (jitter 0.58 of its 2 ms period, over
    0.3): WARN. Without a speed field the twin cannot tell a late stamp from a change of speed, and
    says what would: the speed."""
    node, pub, received, executor = graph
    stamps = hog_runs()["run0_steps_ns"][4750:5750]
    for start in range(0, stamps.size, 500):
        for k in range(start, min(start + 500, stamps.size)):
            pub.publish(command(10.0 + float(stamps[k]), phase=(OMEGA * k * 2e-3) % (2 * math.pi), speed=speed))
        assert spin_until(executor, lambda start=start: len(received) >= min(start + 500, stamps.size) - 1, 20)
    level, message, values = node.diagnostic_report()
    assert level == tail_dynamics.WARN and "jitter" in message, (message, values)
    assert ("send the motor speed" in message) == (speed is None), message
    assert values["commands_without_rates"] == (0 if speed is not None else stamps.size)


def unstamped(phase: float) -> JointState:
    """A command as many controllers send it: header.stamp left at zero."""
    return JointState(name=["motor"], position=[phase], velocity=[OMEGA])


def test_unstamped_commands_are_refused_by_default(graph) -> None:
    node, pub, received, executor = graph
    for k in range(5):
        pub.publish(unstamped(0.1 * k))
    assert spin_until(executor, lambda: node.diagnostics.refused["zero_stamp"] == 5)
    assert not received and node.accepted == 0
    assert node.diagnostic_report()[2]["command_stamps"] == "header"
    with pytest.raises(CommandRejected, match="command_stamps: receive"):                         # the way out
        command_from_joint_state(unstamped(0.0), StampOrigin())


@pytest.mark.parametrize("graph", [[Parameter("command_stamps", value="receive")]], indirect=True)
def test_receive_time_drives_the_tail_from_unstamped_commands(params, graph) -> None:
    """``command_stamps: receive``: a controller that never stamps drives the tail. Each command's
    state is stamped with its receive time (strictly increasing, between the first send and the
    last receipt); up to the first hole the node filled (a stall of this loop), the states are
    exactly the model's integration of the commands at those times; and θ1 follows the commanded
    motor angle (q1 = g·asin(a sin φm)/2, M1–M2)."""
    node, pub, received, executor = graph
    n, rate = 400, 500.0
    phases: list[float] = []
    own: list[int] = []                   # index in ``received`` of each command's own state
    sent_ns: list[int] = []
    before = time.time_ns()
    t0 = time.monotonic()
    for k in range(n):
        pace(t0 + k / rate)
        # The motor angle at the send, as a controller measures it (a loop that falls behind its
        # schedule sends late angles, not the schedule's).
        phases.append((OMEGA * (time.monotonic() - t0)) % (2 * math.pi))
        sent_ns.append(time.time_ns())
        pub.publish(unstamped(phases[-1]))
        assert spin_until(executor, lambda k=k: node.accepted > k and len(received) == node.accepted + node.filled,
                          5)                                       # taken on arrival, one by one
        own.append(len(received) - 1)
    after = time.time_ns()
    assert not node.diagnostics.refused
    states = [received[i] for i in own]
    stamps = [stamp_ns(m.header.stamp) for m in received]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert before <= stamps[0] and stamps[-1] <= after
    offline = TailIntegrator(params, params.pes_stiffness)
    origin = StampOrigin()
    exact = 0
    for k, (phase, msg) in enumerate(zip(phases, states, strict=True)):
        if own[k] != k:                   # a hole was filled before this command: RK4 steps differ from here
            break
        sample = offline.push(Command(origin.seconds(msg.header.stamp), motor_angle=phase, motor_speed=OMEGA))
        assert msg.effort[0] == pytest.approx(float(sample.loads.joint_torque), rel=1e-12, abs=1e-12)
        assert msg.position[0] == pytest.approx(float(sample.loads.theta1), rel=1e-12, abs=1e-15)
        exact = k + 1
    assert exact >= 64                    # no hole is filled before the stream's period is known
    a, g = params.transmission.eccentric_ratio, params.transmission.reel_ratio
    def q1(phase: float) -> float:
        return 0.5 * g * float(reel_from_motor(phase, OMEGA, a).angle)
    theta1_error = np.asarray([abs(msg.position[0] - q1(phase)) for phase, msg in zip(phases, states, strict=True)])
    # A receive time lags its send by the delay to the take (here ~0.1–1 ms: ω·1 ms = 0.038 rad of
    # motor angle, ≤ 0.012 rad of θ1): a command taken later than the typical delay is placed later
    # than its angle. That part, |dq1/dt| times the delay's departure from its median, is allowed
    # on top (a loaded CI run: delays of a few ms, θ1 off by 0.020 rad at the median); the median over
    # the last half keeps a stall of this loop out.
    delay = np.asarray([stamp_ns(m.header.stamp) - t for m, t in zip(states, sent_ns, strict=True)]) * 1e-9
    rate = np.asarray([abs(q1(p + 1e-4) - q1(p - 1e-4)) / 2e-4 * OMEGA for p in phases])       # |dq1/dt| [rad/s]
    late = rate * np.abs(delay - np.median(delay[n // 2:]))
    excess = (theta1_error - late)[n // 2:]
    assert float(np.median(excess)) < 0.01, (np.percentile(theta1_error[n // 2:], [50, 90, 100]),
                                             np.percentile(delay[n // 2:] * 1e3, [10, 50, 90]))
    assert node.diagnostic_report()[2]["command_stamps"] == "receive"


@pytest.mark.parametrize("text, expected", [("motor,reel", ("motor", "reel")),
                                            (" tail_motor , reel_joint ", ("tail_motor", "reel_joint"))])
def test_joint_pairs_are_read(text, expected) -> None:
    assert joint_pair(text) == expected


@pytest.mark.parametrize("text", ["motor", "motor,motor", ",reel", "motor,", "a,b,c", ""])
def test_bad_joint_pairs_are_refused_with_the_form_expected(text) -> None:
    with pytest.raises(ValueError, match="two distinct joint names"):
        joint_pair(text)
    with pytest.raises(ValueError, match="command_joints"):
        with ros_context() as (context, _, _):
            TailDynamics(context=context, parameter_overrides=[Parameter("command_joints", value=text)])


@pytest.mark.parametrize("graph", [[Parameter("command_joints", value="tail_motor,reel_joint")]], indirect=True)
def test_a_controller_s_own_joint_names(params, graph) -> None:
    """``command_joints``: commands naming the joints ``tail_motor`` and ``reel_joint`` drive the
    tail exactly as ``motor``/``reel`` ones do by default (the model's integration, bit for bit);
    the default names are then unknown joints, refused."""
    node, pub, received, executor = graph
    a = params.transmission.eccentric_ratio
    stamps = [1.0 + k * 1e-3 for k in range(200)]
    for t in stamps:
        msg = command(t)
        msg.name = ["reel_joint", "tail_motor"]              # any order, both joints
        phi = msg.position[0]
        reel = reel_from_motor(phi, OMEGA, a)
        msg.position, msg.velocity = [float(reel.angle), phi], [float(reel.rate), OMEGA]
        pub.publish(msg)
    assert spin_until(executor, lambda: len(received) == len(stamps))
    offline = TailIntegrator(params, params.pes_stiffness)
    origin = StampOrigin()
    for t, msg in zip(stamps, received, strict=True):
        phi = (OMEGA * t) % (2 * math.pi)
        reel = reel_from_motor(phi, OMEGA, a)
        sample = offline.push(Command(origin.seconds(msg.header.stamp), motor_angle=phi, motor_speed=OMEGA,
                                      reel_angle=float(reel.angle), reel_rate=float(reel.rate)))
        assert msg.effort[0] == pytest.approx(float(sample.loads.joint_torque), rel=1e-12, abs=1e-12)
    pub.publish(command(2.0))                                # "motor": not this controller's name
    assert spin_until(executor, lambda: node.diagnostics.refused["unknown_joint"] == 1)
    assert len(received) == len(stamps)
