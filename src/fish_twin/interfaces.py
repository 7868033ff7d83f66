"""The twin's topics and their message types (relative names; the namespace is prepended).

One table for the recorder's default topic list, the bag tools and the documentation.
"""

from __future__ import annotations

__all__ = ["RECORDED_ABSOLUTE", "TWIN_TOPICS"]

TWIN_TOPICS: dict[str, str] = {
    "reel/command": "sensor_msgs/msg/JointState",
    "tail/joint_states": "sensor_msgs/msg/JointState",
    "tail/wrench": "geometry_msgs/msg/WrenchStamped",
    "motor/state": "sensor_msgs/msg/JointState",
    "motor/power": "std_msgs/msg/Float64",
    "aes/energy": "std_msgs/msg/Float64",
    "motor/power_stats": "std_msgs/msg/Float64MultiArray",
    "tuner/optimal_aes_stiffness": "std_msgs/msg/Float64",
}
"""Relative topic name → ROS 2 type name of every topic the twin publishes."""

RECORDED_ABSOLUTE: dict[str, str] = {"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
"""Absolute topics recorded by default besides the twin's own."""
