"""The twin's interfaces: one table of topics (name, message type, QoS) and the stamp helpers.

Topic names are relative (the node's namespace is prepended) except ``/diagnostics``. The
nodes create their publishers and subscriptions from this table, the recorder records
:data:`TWIN_TOPICS`, :data:`RECORDED_INPUTS` and :data:`RECORDED_ABSOLUTE` by default,
``simulate --bag`` writes the twin's topics, and the bag tools find them by the same names. No
ROS import: the nodes turn :class:`QosKind` into rclpy profiles (:func:`fish_twin.nodes.common.qos_profile`).
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass
from typing import Any, Protocol

__all__ = [
    "AES_ENERGY",
    "AES_STIFFNESS",
    "COMMAND_JOINTS",
    "DIAGNOSTICS",
    "MOTOR_POWER",
    "MOTOR_POWER_MEASURED",
    "MOTOR_POWER_STATS",
    "MOTOR_STATE",
    "MOTOR_STATE_MEASURED",
    "NS_PER_S",
    "PLAY_DONE",
    "RECORDED_ABSOLUTE",
    "RECORDED_INPUTS",
    "REEL_COMMAND",
    "REEL_COMMAND_INPUT",
    "SIM_ACK",
    "SIM_DONE",
    "SIM_RESUME",
    "TAIL_JOINT_STATES",
    "TAIL_WRENCH",
    "TUNER_AES_COMMAND",
    "TUNER_AES_SETPOINT",
    "TUNER_OPTIMUM",
    "TWIN_TOPICS",
    "QosKind",
    "Stamp",
    "Topic",
    "joint_pair",
    "recorder_takes",
    "set_stamp",
    "stamp_ns",
    "topic_by_name",
]

NS_PER_S = 1_000_000_000


class QosKind(str, enum.Enum):
    """The QoS a topic is offered with."""

    STREAM = "stream"
    """Reliable, volatile, deep keep-last: a 1 kHz stream survives a reader's stall of seconds."""
    LATCHED = "latched"
    """Reliable, transient-local, keep-last 1: a late joiner gets the latest value."""
    DIAGNOSTICS = "diagnostics"
    """Reliable, volatile, keep-last 10 (what ``ros2 topic echo /diagnostics`` expects)."""
    INPUT = "input"
    """A subscription to a source outside the twin: best effort, volatile, deep keep-last. A
    best-effort subscription matches reliable and best-effort publishers alike (PX4-style
    controllers and most drivers publish best effort), and locally it loses nothing while its
    queue keeps up. Override with ``qos_overrides`` (README) where needed."""


@dataclass(frozen=True)
class Topic:
    """One topic of the twin: its name (relative unless it starts with ``/``), type and QoS."""

    name: str
    type_name: str
    qos: QosKind

    def resolve(self, namespace: str) -> str:
        """The absolute name in ``namespace`` (``/fish`` → ``/fish/motor/state``)."""
        return self.name if self.name.startswith("/") else f"{namespace.rstrip('/')}/{self.name}"


_JOINT_STATE = "sensor_msgs/msg/JointState"
_FLOAT64 = "std_msgs/msg/Float64"

REEL_COMMAND = Topic("reel/command", _JOINT_STATE, QosKind.STREAM)
REEL_COMMAND_INPUT = Topic(REEL_COMMAND.name, _JOINT_STATE, QosKind.INPUT)
"""``reel/command`` as tail_dynamics subscribes to it (from our commander or a real controller)."""
"""Joints ``motor`` (φm [rad], ω [rad/s]) and/or ``reel`` (φD [rad], φ̇D [rad/s]); stamp = command time."""
TAIL_JOINT_STATES = Topic("tail/joint_states", _JOINT_STATE, QosKind.STREAM)
"""Joints ``aes`` (θ1 [rad], θ̇1 [rad/s], τJ1 [N m]) and ``pes`` (θs, θ̇s, κ2 θs)."""
TAIL_WRENCH = Topic("tail/wrench", "geometry_msgs/msg/WrenchStamped", QosKind.STREAM)
"""Hydrodynamic force on the tail [N] (force.x = thrust, negative = forward), moment about the base [N m]."""
MOTOR_STATE = Topic("motor/state", _JOINT_STATE, QosKind.STREAM)
"""Joint ``motor``: φm [rad], ω [rad/s], T_m [N m]."""
MOTOR_POWER = Topic("motor/power", _FLOAT64, QosKind.STREAM)
"""P_m [W]."""
AES_ENERGY = Topic("aes/energy", _FLOAT64, QosKind.STREAM)
"""E_aes [J]."""
AES_STIFFNESS = Topic("aes/stiffness", _JOINT_STATE, QosKind.STREAM)
"""The κ1 motor_power computes with: joint ``aes``, position κ1 [N m], header.stamp the first tail
state it applies to; published at the first state and whenever κ1 changes (a setpoint of a
variable-stiffness AES, a parameter), so a bag says which κ1 was in force at every sample."""
MOTOR_POWER_STATS = Topic("motor/power_stats", "std_msgs/msg/Float64MultiArray", QosKind.LATCHED)
"""Per window of whole cycles, laid out as :data:`fish_twin.live.power_window.POWER_STATS_FIELDS`."""
TUNER_OPTIMUM = Topic("tuner/optimal_aes_stiffness", _FLOAT64, QosKind.LATCHED)
"""The last κ1* [N m]."""
TUNER_AES_COMMAND = Topic("tuner/aes_stiffness_command", _FLOAT64, QosKind.LATCHED)
"""The κ1 setpoint [N m] of a variable-stiffness AES (stiffness_scheduler; motor_power follows it
when ``follow_aes_stiffness_command`` is true)."""
TUNER_AES_SETPOINT = Topic("tuner/aes_stiffness_setpoint", _JOINT_STATE, QosKind.STREAM)
"""The same setpoint stamped: joint ``aes``, position κ1 [N m], header.stamp the command stamp it
was decided at; a stream, every one delivered (the latched topic keeps only the last). motor_power
installs each from the tail state after its stamp, whatever the transport did; once one came,
the unstamped ones are not followed."""
MOTOR_STATE_MEASURED = Topic("motor/state_measured", _JOINT_STATE, QosKind.INPUT)
"""A real fish's measured motor state (joint ``motor``: velocity [rad/s], effort [N m]); input."""
MOTOR_POWER_MEASURED = Topic("motor/power_measured", _FLOAT64, QosKind.INPUT)
"""A real fish's measured motor power [W], unstamped; input."""
SIM_ACK = Topic("sim/ack", "std_msgs/msg/Header", QosKind.STREAM)
"""Sim mode: a consumer's acknowledgement (frame_id = its node name, stamp = the newest command
stamp it has handled); the commander stays within ``lockstep_window_s`` of the slowest one."""
SIM_RESUME = Topic("sim/resume", "std_msgs/msg/Header", QosKind.LATCHED)
"""Sim mode: published by the commander when a consumer falls silent (frame_id = its name, stamp =
the older of its last ack and every live consumer's); the consumer respawned in its place resumes
after that stamp."""
SIM_DONE = "[fish_twin] sim run complete:"
"""The line the commander prints once every consumer has acked the last command of a sim run."""
PLAY_DONE = "[fish_twin] play done:"
"""The line bag_player prints once it has published the last message of its bag."""
DIAGNOSTICS = Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", QosKind.DIAGNOSTICS)
"""Every node's status."""

TWIN_TOPICS: tuple[Topic, ...] = (REEL_COMMAND, TAIL_JOINT_STATES, TAIL_WRENCH, MOTOR_STATE, MOTOR_POWER,
                                  AES_ENERGY, AES_STIFFNESS, MOTOR_POWER_STATS, TUNER_OPTIMUM,
                                  TUNER_AES_COMMAND, TUNER_AES_SETPOINT)
"""Every topic the twin publishes (relative names), recorded by default."""

RECORDED_INPUTS: tuple[Topic, ...] = (MOTOR_STATE_MEASURED, MOTOR_POWER_MEASURED)
"""A real fish's measured power, recorded by default: a bag made beside the fish is analysed with it
(``fish-twin analyze --power measured``). The commands, ``reel/command``, are among the twin's own."""

RECORDED_ABSOLUTE: tuple[Topic, ...] = (DIAGNOSTICS,)
"""Absolute topics recorded by default besides the twin's own."""

_ALL = (*TWIN_TOPICS, *RECORDED_INPUTS, DIAGNOSTICS)


def topic_by_name(absolute_name: str, namespace: str) -> Topic | None:
    """The table's topic that ``absolute_name`` is in ``namespace``, or None."""
    return next((t for t in _ALL if t.resolve(namespace) == absolute_name), None)


def recorder_takes(absolute_name: str, namespace: str, *, twin_topics: bool, topics: str, topic_regex: str) -> bool:
    """Whether bag_recorder with these parameters records ``absolute_name``, a topic of the table.

    Every one with ``twin_topics``; else one named in ``topics`` (comma-separated; relative names
    resolve in ``namespace``) or matched by ``topic_regex``. The recorder subscribes those at
    start-up; the launcher asks the same of its ``--param`` items (who waits for the recorder).
    """
    if twin_topics:
        return True
    ns = namespace.rstrip("/")
    listed = {t if t.startswith("/") else f"{ns}/{t}" for t in (x.strip() for x in topics.split(",")) if t}
    return absolute_name in listed or bool(topic_regex and re.search(topic_regex, absolute_name))


class Stamp(Protocol):
    """A builtin_interfaces/Time (rclpy or rosbags): whole seconds and nanoseconds."""

    sec: Any
    nanosec: Any


def stamp_ns(stamp: Stamp) -> int:
    """A message stamp as integer nanoseconds since its clock's epoch (exact; no float rounding)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def set_stamp(stamp: Stamp, ns: int) -> Stamp:
    """Write integer nanoseconds ``ns`` into ``stamp`` (in place) and return it."""
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)
    return stamp


COMMAND_JOINTS = ("motor", "reel")
"""The joint names of a ``reel/command`` JointState (our commander's; ``command_joints`` names a controller's)."""


def joint_pair(text: str) -> tuple[str, str]:
    """``"motor,reel"`` → ``("motor", "reel")``: a controller's motor and reel joint names (``command_joints``).

    Raises ValueError unless the text holds two distinct non-empty names.
    """
    names = tuple(part.strip() for part in text.split(","))
    if len(names) != 2 or not all(names) or names[0] == names[1]:
        raise ValueError(f"command_joints = {text!r}: must be two distinct joint names, motor first, "
                         "comma separated (e.g. 'motor,reel')")
    return names[0], names[1]
