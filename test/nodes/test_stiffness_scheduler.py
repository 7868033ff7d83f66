"""stiffness_scheduler and motor_power in-process: setpoints from the command stream, followed by
motor_power; malformed commands and setpoints are refused with a reason and change nothing."""

from __future__ import annotations

import math
import time

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from fish_twin.nodes.motor_power import MotorPower
from fish_twin.nodes.qos import latched_qos, reliable_qos
from fish_twin.nodes.stamps import s_to_stamp
from fish_twin.nodes.stiffness_scheduler import StiffnessSchedulerNode

from ..ros_helpers import ros_context, spin_until

pytestmark = pytest.mark.ros


def command(t: float, omega: float) -> JointState:
    msg = JointState()
    s_to_stamp(100.0 + t, msg.header.stamp)
    msg.name, msg.position, msg.velocity = ["motor"], [(omega * t) % (2 * math.pi)], [omega]
    return msg


def test_setpoints_follow_the_frequency_and_motor_power_installs_them() -> None:
    with ros_context() as (context, executor, _):
        scheduler = StiffnessSchedulerNode(context=context)
        motor = MotorPower(context=context, parameter_overrides=[Parameter("follow_aes_stiffness_command",
                                                                           value=True)])
        peer = Node("probe", context=context)
        pub = peer.create_publisher(JointState, "reel/command", 1000)
        bad_setpoint = peer.create_publisher(Float64, "tuner/aes_stiffness_command", latched_qos(1))
        for n in (scheduler, motor, peer):
            executor.add_node(n)
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0
                          and motor.count_publishers("tuner/aes_stiffness_command") >= 1)
        expected = scheduler.scheduler.table.at(6.0)
        for k in range(1500):                          # 1.5 s at 6 Hz: the actuator settles
            pub.publish(command(k * 1e-3, 2 * math.pi * 6.0))
            if k % 50 == 0:
                executor.spin_once(timeout_sec=0.0)
        assert spin_until(executor, lambda: motor.installed == pytest.approx(expected, rel=1e-9), 10), (
            motor.installed, expected)
        assert scheduler.scheduler.follower.value == pytest.approx(expected)
        # malformed input: refused, the state kept
        bad = command(2.0, 2 * math.pi * 6.0)
        bad.velocity = [float("nan")]
        pub.publish(bad)
        bad_setpoint.publish(Float64(data=-3.0))
        assert spin_until(executor, lambda: motor.diagnostics.refused.get("bad_aes_command", 0) == 1
                          and scheduler.diagnostics.refused.get("non_finite", 0) == 1, 10), (
            motor.diagnostics.refused, scheduler.diagnostics.refused)
        assert motor.installed == pytest.approx(expected, rel=1e-9)
        # Followed stamped: every setpoint came on the stamped stream; an unstamped copy (latched,
        # keep-last 1: a burst keeps only its last) is followed only until the first stamped one
        # is in (it may arrive first), then ignored.
        published = scheduler.scheduler.published
        assert motor.stamped_setpoints == published > 1
        unstamped_followed = motor.setpoints - motor.stamped_setpoints
        assert unstamped_followed <= 1 and 0 < unstamped_followed + motor.unstamped_ignored <= published
        bad_stamped = peer.create_publisher(JointState, "tuner/aes_stiffness_setpoint", reliable_qos())
        assert spin_until(executor, lambda: bad_stamped.get_subscription_count() > 0, 10)
        bad_stamped.publish(JointState(name=["pes"], position=[2.0]))
        bad_stamped.publish(JointState(name=["aes"], position=[float("inf")]))
        assert spin_until(executor, lambda: motor.diagnostics.refused.get("bad_aes_setpoint", 0) == 2, 10), (
            motor.diagnostics.refused)
        assert motor.installed == pytest.approx(expected, rel=1e-9)
        for n in (scheduler, motor, peer):
            n.destroy_node()


@pytest.mark.parametrize("stamps", ["header", "receive"])
def test_the_scheduler_reads_commands_as_tail_dynamics_is_told_to(stamps: str) -> None:
    """The same ``command_joints`` and ``command_stamps`` as tail_dynamics (nodes/command_input.py):
    a controller's own joint names, and with ``receive`` unstamped commands, whose setpoints are
    then stamped with their commands' receive times."""
    overrides = [Parameter("command_joints", value="tail_motor,reel_joint"), Parameter("command_stamps", value=stamps)]
    with ros_context() as (context, executor, _):
        scheduler = StiffnessSchedulerNode(context=context, parameter_overrides=overrides)
        peer = Node("probe", context=context)
        pub = peer.create_publisher(JointState, "reel/command", 1000)
        setpoints: list[JointState] = []
        peer.create_subscription(JointState, "tuner/aes_stiffness_setpoint", setpoints.append, 1000)
        for n in (scheduler, peer):
            executor.add_node(n)
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0
                          and peer.count_publishers("tuner/aes_stiffness_setpoint") >= 1)
        omega = 2 * math.pi * 6.0
        for k in range(300):
            msg = command(k * 1e-3, omega)
            msg.name = ["tail_motor"]
            if stamps == "receive":
                msg.header.stamp.sec, msg.header.stamp.nanosec = 0, 0
            pub.publish(msg)
            if k % 20 == 0:
                executor.spin_once(timeout_sec=0.0)
        assert spin_until(executor, lambda: scheduler.last_setpoint is not None and setpoints, 10)
        assert not scheduler.diagnostics.refused
        first = setpoints[0].header.stamp.sec + 1e-9 * setpoints[0].header.stamp.nanosec
        # header: the command's stamp (100 s + t); receive: the wall clock of its receipt.
        assert (abs(first - time.time()) < 60) == (stamps == "receive"), first
