"""run_twin's options for an external controller's commands: checked before anything starts, and
passed to both nodes that read reel/command."""

from __future__ import annotations

import pytest

from fish_twin.runtime import launcher
from fish_twin.runtime.node_list import NODES

pytestmark = pytest.mark.ros          # launcher.main brings up a graph (these calls stop before it does)


def test_the_controller_options_reach_both_readers_of_the_commands() -> None:
    overrides = launcher.controller_overrides("tail_motor,reel_joint", "receive")
    assert overrides == ["tail_dynamics:command_joints:=tail_motor,reel_joint", "tail_dynamics:command_stamps:=receive",
                         "stiffness_scheduler:command_joints:=tail_motor,reel_joint",
                         "stiffness_scheduler:command_stamps:=receive"]
    assert launcher.controller_overrides(None, None) == []
    by_name = {e.name: e for e in NODES}
    params = launcher.config_file("twin.params.yaml")

    def argv(node: str, items: list[str]) -> list[str]:
        return launcher.node_argv(by_name[node], namespace="/fish", params_file=params, fish_params=None,
                                  sim=False, overrides=items)
    # Each reaches the node as -p, in order: an explicit --param after them wins.
    assert argv("tail_dynamics", [*overrides, "tail_dynamics:command_stamps:=header"])[-6:] == [
        "-p", "command_joints:=tail_motor,reel_joint", "-p", "command_stamps:=receive", "-p", "command_stamps:=header"]
    assert not any("command_" in a for a in argv("motor_power", overrides))


@pytest.mark.parametrize("argv, message", [
    (["--command-joints", "motor"], "two distinct joint names"),
    (["--command-joints", "reel,reel"], "two distinct joint names"),
    (["--sim", "--command-stamps", "receive"], "wall-time mode"),
])
def test_bad_controller_options_exit_2_before_anything_starts(argv, message, capsys) -> None:
    assert launcher.main([*argv, "--duration", "1"]) == 2
    assert message in capsys.readouterr().err
