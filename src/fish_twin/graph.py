"""The node graph of the twin: one list, used by the embedded launcher and the ros2 launch file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["NODES", "NodeEntry", "config_dir"]


@dataclass(frozen=True)
class NodeEntry:
    """One node: its ROS name, Python module (with ``main()``) and console script."""

    name: str
    module: str
    executable: str
    role: str          # "core"; "commander" (left out beside a real controller); "recorder" (only to record)


NODES: tuple[NodeEntry, ...] = (
    NodeEntry("bag_recorder", "fish_twin.nodes.bag_recorder", "fish-twin-bag-recorder", "recorder"),
    NodeEntry("reel_commander", "fish_twin.nodes.reel_commander", "fish-twin-reel-commander", "commander"),
    NodeEntry("tail_dynamics", "fish_twin.nodes.tail_dynamics", "fish-twin-tail-dynamics", "core"),
    NodeEntry("motor_power", "fish_twin.nodes.motor_power", "fish-twin-motor-power", "core"),
    NodeEntry("stiffness_tuner", "fish_twin.nodes.stiffness_tuner", "fish-twin-stiffness-tuner", "core"),
)


def config_dir() -> Path:
    """The repository's ``config/`` directory."""
    return Path(__file__).resolve().parents[2] / "config"
