"""run_twin's options for an external controller's commands: checked before anything starts, and
passed to both nodes that read reel/command."""

from __future__ import annotations

import pytest

from fish_twin.interfaces import REEL_COMMAND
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


@pytest.mark.parametrize("items, expected", [
    ([], True),                                                           # twin_topics on: the chain
    (["bag_recorder:twin_topics:=false"], False),
    (["bag_recorder:twin_topics:=false", "bag_recorder:topics:=reel/command"], True),
    (["bag_recorder:twin_topics:=false", "bag_recorder:topics:='/fish/motor/power, /fish/reel/command'"], True),
    (["bag_recorder:twin_topics:=false", "bag_recorder:topics:=/other/reel/command"], False),
    (["bag_recorder:twin_topics:=false", "bag_recorder:topic_regex:=reel/.*"], True),
    (["bag_recorder:twin_topics:=false", "bag_recorder:twin_topics:=true"], True),        # the last one wins
])
def test_the_commander_waits_for_the_recorder_only_if_it_records_the_commands(items, expected) -> None:
    # A recorder of other topics alone is no subscriber the commander can wait for: it waited the
    # whole await_timeout_s (15 s) for it.
    assert launcher.records_topic(items, "/fish/", REEL_COMMAND) is expected
    waits = launcher.discovery_waits(commander=True, schedule=False, record=True, recorder_on_commands=expected)
    assert f"reel_commander:await_subscribers:={1 + int(expected)}" in waits
    assert any(w.startswith("bag_recorder:await_publishers:=") for w in waits)


@pytest.mark.parametrize("argv, message", [
    (["--play", "{tmp}/missing"], "does not exist"),
    (["--play", "{tmp}/empty"], "no metadata.yaml"),
    (["--play", "{bag}", "--frequency", "4"], "--frequency does not apply"),
    (["--play", "{bag}", "--sim", "--profile", "0:2"], "--sim, --profile does not apply"),
])
def test_bad_play_options_exit_2_before_anything_starts(argv, message, tmp_path, capsys) -> None:
    (tmp_path / "empty").mkdir()
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    args = [a.format(tmp=tmp_path, bag=bag) for a in argv]
    assert launcher.main([*args, "--duration", "1"]) == 2
    assert message in capsys.readouterr().err


def test_the_player_takes_the_commanders_place_and_waits_like_it() -> None:
    waits = launcher.discovery_waits(commander=False, player=True, schedule=True, record=True)
    assert "bag_player:await_subscribers:=3" in waits and not any(w.startswith("reel_commander") for w in waits)
    # motor_power and the recorder on the measured power it plays; the recorder only where it records it
    assert "bag_player:await_topic_subscribers:='motor/state_measured=2,motor/power_measured=2'" in waits
    waits = launcher.discovery_waits(commander=False, player=True, schedule=False, record=True,
                                     recorder_on_measured=[])
    assert "bag_player:await_topic_subscribers:='motor/state_measured=1,motor/power_measured=1'" in waits
