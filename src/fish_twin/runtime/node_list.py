"""The node graph of the twin: one list, used by the embedded launcher and the ros2 launch file."""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["NODES", "NodeEntry", "NodeRole"]


class NodeRole(str, enum.Enum):
    """When a node is started."""

    CORE = "core"
    """Always."""
    COMMANDER = "commander"
    """Left out beside a real controller (``--no-commander``)."""
    RECORDER = "recorder"
    """Only to record (``--record``)."""
    SCHEDULER = "scheduler"
    """Only for a variable-stiffness AES (``--schedule``; motor_power then follows its setpoints)."""
    PLAYER = "player"
    """Only to replay a recorded controller (``--play BAG``), in the commander's place."""


@dataclass(frozen=True)
class NodeEntry:
    """One node: its ROS name, Python module (with ``main()``), console script and role."""

    name: str
    module: str
    executable: str
    role: NodeRole


NODES: tuple[NodeEntry, ...] = (
    NodeEntry("bag_recorder", "fish_twin.nodes.bag_recorder", "fish-twin-bag-recorder", NodeRole.RECORDER),
    NodeEntry("bag_player", "fish_twin.nodes.bag_player", "fish-twin-bag-player", NodeRole.PLAYER),
    NodeEntry("reel_commander", "fish_twin.nodes.reel_commander", "fish-twin-reel-commander", NodeRole.COMMANDER),
    NodeEntry("tail_dynamics", "fish_twin.nodes.tail_dynamics", "fish-twin-tail-dynamics", NodeRole.CORE),
    NodeEntry("motor_power", "fish_twin.nodes.motor_power", "fish-twin-motor-power", NodeRole.CORE),
    NodeEntry("stiffness_tuner", "fish_twin.nodes.stiffness_tuner", "fish-twin-stiffness-tuner", NodeRole.CORE),
    NodeEntry("stiffness_scheduler", "fish_twin.nodes.stiffness_scheduler", "fish-twin-stiffness-scheduler",
              NodeRole.SCHEDULER),
)
