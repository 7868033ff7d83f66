"""The fish_twin graph for ``ros2 launch`` (a sourced ROS 2 installation with fish_twin installed).

    ros2 launch launch_scripts/fish_twin.launch.py namespace:=/fish frequency_hz:=6.0
    ros2 launch launch_scripts/fish_twin.launch.py play:=bags/real_fish record:=bags/twin_on_it

The node list comes from :data:`fish_twin.runtime.node_list.NODES`, the same list the embedded launcher
(``launch_scripts/run_twin.py``) uses, and the parameter files are the same
(``config/twin.params.yaml`` plus ``config/fish.yaml`` through each node's ``params_file``).
Each node is started through its console script (``pip install -e .`` puts them on PATH).
"""

from __future__ import annotations

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from fish_twin.paths import config_file
from fish_twin.runtime.discovery import use_fast_discovery
from fish_twin.runtime.node_list import NODES, NodeRole
from fish_twin.runtime.shm_clean import clean_stuck_port_mutexes, clean_zombie_shm


def generate_launch_description() -> LaunchDescription:
    clean_zombie_shm()         # what killed processes left in /dev/shm (as run_twin.py does)
    clean_stuck_port_mutexes()
    namespace = LaunchConfiguration("namespace")
    fish_params = LaunchConfiguration("fish_params")
    args = [
        DeclareLaunchArgument("namespace", default_value="/fish"),
        DeclareLaunchArgument("params_file", default_value=str(config_file("twin.params.yaml"))),
        DeclareLaunchArgument("fish_params", default_value=str(config_file("fish.yaml"))),
        DeclareLaunchArgument("frequency_hz", default_value="6.0"),
        DeclareLaunchArgument("no_commander", default_value="false",
                              description="true: follow an external reel/command publisher"),
        DeclareLaunchArgument("record", default_value="", description="bag directory to record into"),
        DeclareLaunchArgument("play", default_value="",
                              description="a bag of a controller's commands to replay in the commander's place"),
        DeclareLaunchArgument("schedule", default_value="false",
                              description="true: variable-stiffness AES (stiffness_scheduler, motor_power follows)"),
        DeclareLaunchArgument("command_joints", default_value="motor,reel",
                              description="an external controller's motor and reel joint names in reel/command"),
        DeclareLaunchArgument("command_stamps", default_value="header",
                              description="header, or receive: time unstamped commands on arrival"),
    ]
    nodes = []
    for entry in NODES:
        overrides: dict[str, object] = {"params_file": fish_params}
        if entry.name == "reel_commander":
            overrides["frequency_hz"] = LaunchConfiguration("frequency_hz")
        if entry.name == "motor_power":
            overrides["follow_aes_stiffness_command"] = LaunchConfiguration("schedule")
        if entry.name in ("tail_dynamics", "stiffness_scheduler"):       # the two readers of reel/command
            overrides["command_joints"] = LaunchConfiguration("command_joints")
            overrides["command_stamps"] = LaunchConfiguration("command_stamps")
        condition = None
        no_commander = PythonExpression(["'", LaunchConfiguration("no_commander"), "'.lower() == 'true' or '",
                                         LaunchConfiguration("play"), "' != ''"])
        if entry.role is NodeRole.COMMANDER:
            condition = UnlessCondition(no_commander)
        elif entry.role is NodeRole.PLAYER:
            overrides["bag"] = LaunchConfiguration("play")
            condition = IfCondition(PythonExpression(["'", LaunchConfiguration("play"), "' != ''"]))
        elif entry.role is NodeRole.SCHEDULER:
            condition = IfCondition(LaunchConfiguration("schedule"))
        elif entry.role is NodeRole.RECORDER:
            overrides["output_dir"] = LaunchConfiguration("record")
            condition = IfCondition(PythonExpression(["'", LaunchConfiguration("record"), "' != ''"]))
        nodes.append(Node(
            executable=entry.executable, name=entry.name, namespace=namespace, output="screen",
            parameters=[LaunchConfiguration("params_file"), overrides],
            condition=condition,
        ))
    # The same fast-discovery profile as run_twin.py, unless you set your own (fish_twin.runtime.discovery).
    env: dict[str, str] = dict(os.environ)
    use_fast_discovery(env)
    profile = [SetEnvironmentVariable(name, env[name])
               for name in ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE",
                            "ROS_AUTOMATIC_DISCOVERY_RANGE")
               if name in env and env[name] != os.environ.get(name)]
    return LaunchDescription([*args, *profile, *nodes])
