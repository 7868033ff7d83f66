"""motor_power in-process: from tail/joint_states alone, P_m, T_m, E_aes and window statistics
equal the model's (which knows the exact drive); the installed AES can be changed at runtime and
bad values are refused."""

from __future__ import annotations

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from fish_twin.live.command import Command
from fish_twin.live.power_window import PowerStats, PowerWindow
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.transmission import aes_energy, motor_power, motor_torque, power_split
from fish_twin.nodes.motor_power import MotorPower
from fish_twin.nodes.qos import latched_qos
from fish_twin.nodes.stamps import StampOrigin, s_to_stamp

from ..ros_helpers import ros_context, spin_until

pytestmark = pytest.mark.ros

F_HZ = 6.0
OMEGA = 2 * math.pi * F_HZ


@pytest.fixture
def graph(params):
    with ros_context() as (context, executor, _):
        node = MotorPower(context=context, parameter_overrides=[Parameter("window_cycles", value=1)])
        peer = Node("probe", context=context)
        got: dict[str, list] = {"power": [], "state": [], "energy": [], "stats": [], "stiffness": []}
        tail_pub = peer.create_publisher(JointState, "tail/joint_states", 1000)
        peer.create_subscription(Float64, "motor/power", got["power"].append, 1000)
        peer.create_subscription(JointState, "motor/state", got["state"].append, 1000)
        peer.create_subscription(Float64, "aes/energy", got["energy"].append, 1000)
        peer.create_subscription(JointState, "aes/stiffness", got["stiffness"].append, 1000)
        peer.create_subscription(Float64MultiArray, "motor/power_stats", got["stats"].append, latched_qos(10))
        executor.add_node(node)
        executor.add_node(peer)
        assert spin_until(executor, lambda: tail_pub.get_subscription_count() > 0
                          and node.count_subscribers("motor/power") > 0
                          and node.count_subscribers("motor/power_stats") > 0)
        integ = TailIntegrator(params, params.pes_stiffness)
        yield node, tail_pub, got, executor, integ


def feed(integ, tail_pub, n: int, start: float) -> list:
    """Publish the tail states of n commands (as tail_dynamics would); return the model samples."""
    samples = []
    origin = StampOrigin()
    for k in range(n):
        t = start + k * 1e-3
        cmd = JointState()
        s_to_stamp(t, cmd.header.stamp)
        cmd.name, cmd.position, cmd.velocity = ["motor"], [(OMEGA * t) % (2 * math.pi)], [OMEGA]
        sample = integ.push(Command(origin.seconds(cmd.header.stamp), motor_angle=cmd.position[0],
                                    motor_speed=OMEGA))
        tail = JointState()
        tail.header.stamp = cmd.header.stamp
        tail.name = ["aes", "pes"]
        tail.position = [float(sample.loads.theta1), float(sample.loads.theta_s)]
        tail.velocity = [float(sample.loads.theta1_rate), float(sample.loads.theta_s_rate)]
        tail.effort = [float(sample.loads.joint_torque), 0.0]
        tail_pub.publish(tail)
        samples.append(sample)
    return samples


def test_outputs_equal_the_model(params, graph) -> None:
    node, pubs, got, executor, integ = graph
    samples = feed(integ, pubs, 400, 1.0)
    assert spin_until(executor, lambda: len(got["power"]) == 400 and len(got["energy"]) == 400)
    k1 = node.installed
    assert k1 == pytest.approx(params.aes_stiffness)
    window = PowerWindow(1, aes_stiffness=k1, pes_stiffness=params.pes_stiffness)
    expected_stats = []
    for s, p, st, e in zip(samples, got["power"], got["state"], got["energy"], strict=True):
        tau = s.loads.joint_torque
        # The node rebuilds φ̈D from the reel track (cubic Hermite), the model has it exactly.
        assert p.data == pytest.approx(float(motor_power(tau, s.drive, k1, params)), rel=1e-5, abs=1e-6)
        assert st.effort[0] == pytest.approx(float(motor_torque(tau, s.drive, k1, params)), rel=1e-5, abs=1e-6)
        assert st.position[0] == pytest.approx((OMEGA * (s.stamp_s + 1.0)) % (2 * math.pi), abs=1e-7)
        assert e.data == pytest.approx(float(aes_energy(k1, s.drive.beta)), rel=1e-12, abs=1e-15)
        a, b = power_split(tau, s.drive, params)
        phase = (OMEGA * (s.stamp_s + 1.0)) % (2 * math.pi)      # the feed started at 1.0 s
        out = window.add(s.stamp_s, phase, float(a), float(b), p.data, OMEGA)
        if out:
            expected_stats.append(out)
    assert spin_until(executor, lambda: len(got["stats"]) == len(expected_stats) >= 1)
    live = PowerStats.from_list(list(got["stats"][-1].data))
    assert live.cycles == 1 and live.aes_stiffness == k1
    assert live.power_var == pytest.approx(expected_stats[-1].power_var, rel=1e-5)
    assert live.ab_cov == pytest.approx(expected_stats[-1].ab_cov, rel=1e-5)
    assert live.frequency_hz == pytest.approx(F_HZ, rel=1e-6)


def test_the_stiffness_in_force_is_published_at_the_first_state_and_at_each_change(params, graph) -> None:
    node, pubs, got, executor, integ = graph
    assert spin_until(executor, lambda: node.count_subscribers("aes/stiffness") > 0)
    first = feed(integ, pubs, 50, 1.0)
    assert spin_until(executor, lambda: len(got["power"]) == 50 and len(got["stiffness"]) >= 1)
    assert node.set_parameters([Parameter("aes_stiffness", value=2.5)])[0].successful
    second = feed(integ, pubs, 50, 1.05)
    assert spin_until(executor, lambda: len(got["power"]) == 100 and len(got["stiffness"]) >= 2)
    executor.spin_once(timeout_sec=0.1)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got["state"]]
    changes = [(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, list(m.name), list(m.position))
               for m in got["stiffness"]]
    # One per κ1 in force, stamped with the first state computed with it (as its E_aes shows, M9).
    assert changes == [(stamps[0], ["aes"], [params.aes_stiffness]), (stamps[50], ["aes"], [2.5])]
    assert got["energy"][49].data == pytest.approx(float(aes_energy(params.aes_stiffness, first[-1].drive.beta)),
                                                   rel=1e-12, abs=1e-15)
    assert got["energy"][50].data == pytest.approx(float(aes_energy(2.5, second[0].drive.beta)), rel=1e-12, abs=1e-15)


def test_installed_aes_changes_at_runtime_and_bad_values_are_refused(params, graph) -> None:
    node, *_ = graph
    assert node.set_parameters([Parameter("aes_thickness_mm", value=0.8)])[0].successful
    assert node.installed == pytest.approx(2.8355, rel=1e-4)
    assert node.set_parameters([Parameter("aes_stiffness", value=1.5)])[0].successful
    assert node.installed == 1.5
    for name, value in (("aes_stiffness", -0.1), ("aes_stiffness", float("nan")), ("aes_thickness_mm", 0.0),
                        ("model_convention", "imaginary"), ("window_cycles", 0)):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and result.reason
    assert node.installed == 1.5


def test_diagnostics_flag_torque_and_power_limits(params, graph) -> None:
    node, tail_pub, got, executor, integ = graph
    level, _, values = node.diagnostic_report()
    assert level == 0                                           # OK before anything happened
    feed(integ, tail_pub, 200, 5.0)
    assert spin_until(executor, lambda: len(got["power"]) == 200)
    level, _, values = node.diagnostic_report()
    assert level == 0 and values["peak_power"] < params.motor.power_allowable
    # The same motion with a 40x stiffer AES: the motor torque and power go over their limits.
    # Read from /diagnostics: the peaks are per report period, and the node's 1 Hz report can come
    # between the last sample and a direct call here (a CI run then saw "ok").
    reports: list[DiagnosticArray] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", reports.append, 50)
    from rclpy.parameter import Parameter as P
    assert node.set_parameters([P("aes_stiffness", value=40.0)])[0].successful
    feed(TailIntegrator(params, params.pes_stiffness), tail_pub, 200, 6.0)
    assert spin_until(executor, lambda: len(got["power"]) == 400)
    node.diagnostics.publish()

    def flagged() -> list[DiagnosticStatus]:
        return [st for r in reports for st in r.status if st.name.endswith("motor_power")
                and st.level == DiagnosticStatus.ERROR and "P_allow" in st.message]
    assert spin_until(executor, lambda: len(flagged()) > 0), [st.message for r in reports for st in r.status]
    values = {kv.key: kv.value for kv in flagged()[0].values}
    assert float(values["peak_torque"]) > params.motor.torque_max


def test_it_awaits_the_publishers_it_is_told_to() -> None:
    """``await_publishers`` (set by the launcher): the topics none of whose publishers its
    subscriptions matched yet, until one comes; run_node prints the ready line only then."""
    with ros_context() as (context, executor, _):
        node = MotorPower(context=context, parameter_overrides=[
            Parameter("follow_aes_stiffness_command", value=True),
            Parameter("await_publishers", value="tail/joint_states, tuner/aes_stiffness_command")])
        executor.add_node(node)
        assert node.awaiting() == ["/tail/joint_states", "/tuner/aes_stiffness_command"]
        peer = Node("peer", context=context)
        peer.create_publisher(JointState, "tail/joint_states", 10)
        assert spin_until(executor, lambda: node.awaiting() == ["/tuner/aes_stiffness_command"], 20)
        peer.create_publisher(Float64, "tuner/aes_stiffness_command", latched_qos())
        assert spin_until(executor, lambda: node.awaiting() == [], 20)


def test_unstamped_measured_states_are_timed_at_reception(params, graph) -> None:
    """A measured motor state with header.stamp unset is timed by the node's clock at reception
    (as ``motor/power_measured``): paired with the tail states around that time, none dropped as
    too old; both counts are in /diagnostics."""
    node, tail_pub, _, executor, integ = graph
    peer = Node("measured_probe", context=node.context)
    executor.add_node(peer)
    pub = peer.create_publisher(JointState, "motor/state_measured", 1000)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0)
    # Tail states stamped on the wall clock (the node's clock) up to now, then the measured states
    # (received after the last tail state: they wait for the stream), then tail states after them.
    feed(integ, tail_pub, 500, time.time() - 0.5)
    assert spin_until(executor, lambda: node.samples == 500)
    for _ in range(50):
        pub.publish(JointState(name=["motor"], velocity=[OMEGA], effort=[0.1]))     # no stamp
    assert spin_until(executor, lambda: len(node._measured._pending) + node._measured.used == 50)
    feed(TailIntegrator(params, params.pes_stiffness), tail_pub, 500, time.time() + 0.01)
    assert spin_until(executor, lambda: node._measured.used == 50), (node._measured.used, node._measured.too_old)
    values = node.diagnostic_report()[2]
    assert values["measured_samples_used"] == 50 and values["measured_samples_too_old"] == 0
    stamped = JointState(name=["motor"], velocity=[OMEGA], effort=[0.1])
    s_to_stamp(1.0, stamped.header.stamp)                   # stamped on another clock: far behind
    pub.publish(stamped)
    assert spin_until(executor, lambda: node._measured.too_old == 1)
    assert node.diagnostic_report()[2]["measured_samples_too_old"] == 1
    # A driver that publishes other joints beside the motor's: those are left out. One without the
    # motor's joint, or without its effort, is refused and counted.
    before = node._measured.used + len(node._measured._pending)
    pub.publish(JointState(name=["encoder", "motor"], velocity=[0.0, OMEGA], effort=[0.0, 0.1]))
    assert spin_until(executor, lambda: node._measured.used + len(node._measured._pending) == before + 1)
    pub.publish(JointState(name=["encoder"], velocity=[OMEGA], effort=[0.1]))
    pub.publish(JointState(name=["motor"], velocity=[OMEGA]))
    assert spin_until(executor, lambda: node.diagnostics.refused["bad_measured"] == 2)


def test_a_measured_delay_is_taken_off_the_measurements_time(params, graph) -> None:
    """``measured_delay_s``: a measured power timed D s after the motor's instant (transport, a
    driver's filter) is paired at its time less D; a delay outside ±1 s is refused and the old kept."""
    node, tail_pub, _, executor, integ = graph
    peer = Node("delayed_probe", context=node.context)
    executor.add_node(peer)
    pub = peer.create_publisher(JointState, "motor/state_measured", 1000)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0)
    assert node.set_parameters([Parameter("measured_delay_s", value=0.003)])[0].successful
    assert not node.set_parameters([Parameter("measured_delay_s", value=2.0)])[0].successful
    start = time.time()
    feed(integ, tail_pub, 100, start)
    assert spin_until(executor, lambda: node.samples == 100)
    ahead = JointState(name=["motor"], velocity=[OMEGA], effort=[0.1])
    s_to_stamp(start + 0.5, ahead.header.stamp)             # after the last tail state: it waits
    pub.publish(ahead)
    assert spin_until(executor, lambda: len(node._measured._pending) == 1)
    assert node._measured._pending[0][0] == pytest.approx(node._origin.seconds(ahead.header.stamp) - 0.003, abs=1e-9)
