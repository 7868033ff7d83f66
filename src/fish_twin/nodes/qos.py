"""QoS profiles of the twin's topics (from the table in :mod:`fish_twin.interfaces`)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from fish_twin.interfaces import QosKind, Topic

__all__ = ["latched_qos", "qos_profile", "reliable_qos"]


def qos_profile(topic: Topic) -> QoSProfile:
    """The rclpy QoS profile of a topic of the table (:data:`fish_twin.interfaces.TWIN_TOPICS`)."""
    if topic.qos is QosKind.LATCHED:
        return latched_qos()
    if topic.qos is QosKind.DIAGNOSTICS:
        return reliable_qos(10)
    if topic.qos is QosKind.INPUT:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
    return reliable_qos()


def reliable_qos(depth: int = 5000) -> QoSProfile:
    """Reliable, volatile, keep-last ``depth``.

    With the default depth a 1 kHz stream survives a 5 s stall of its reader (1 s at 5x real time).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable, transient-local: late joiners get the last ``depth`` messages."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
