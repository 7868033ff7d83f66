"""A real fish's recording replayed into the twin (``run_twin.py --play BAG``): the live graph runs on the
controller's recorded commands and the motor's recorded measured power, the tuner answers for the real fish
while it plays, the graph stops by itself once the bag is played, and its own recording analyses as the
source does."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from fish_twin.bag.analyze import analyze_bag, open_reader
from fish_twin.bag.measured import analyze_measured_bag
from fish_twin.client import TwinClient
from fish_twin.live.power_window import PowerSource
from fish_twin.model.analysis import tune
from fish_twin.model.params import FishParams

from .bag.test_measured_analysis import F_HZ, real_fish, write_real_fish_bag
from .graph_process import running_graph
from .ros_helpers import private_domain

pytestmark = [pytest.mark.ros, pytest.mark.timeout(180)]


def _count(path: Path, topic: str) -> int:
    reader, _ = open_reader(path)
    try:
        return sum(c.msgcount for c in reader.connections if c.topic == topic)
    finally:
        reader.close()


def test_a_real_fishs_bag_replayed_into_the_twin(params: FishParams, monkeypatch, tmp_path: Path) -> None:
    domain = private_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    fish = real_fish(params)
    source, replayed = tmp_path / "real_fish", tmp_path / "twin_on_it"
    write_real_fish_bag(source, fish, measured="state", seconds=12.0)   # the tuner is asked while it plays
    with running_graph(domain, "--play", str(source), "--record", str(replayed),
                       "--param", "motor_power:power_source:=measured",
                       "--param", "stiffness_tuner:source:=measured") as graph:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        with TwinClient() as twin:
            stats = twin.wait_for_stats(count=2, timeout_s=30)
            assert stats.power_source is PowerSource.MEASURED
            report = twin.tune()
        done = graph.wait_for_line(r"play done:", 60)
        stopped = graph.wait_for_line(r"\[run_twin\] stopped; exit codes", 60)
        assert done and stopped, graph.output()
        code = graph.proc.wait(30)
    # bag_player ended itself at its teardown deadline once in a CI run under Jazzy, after 'play done'.
    assert code == 0 and set(graph.node_exit_codes()) == {"bag_recorder", "bag_player", "tail_dynamics",
                                                          "motor_power", "stiffness_tuner"}, stopped
    played, total = (int(n) for n in re.search(r"(\d+) messages of (\d+)", done).groups())
    assert played == total == _count(source, "/fish/reel/command") + _count(source, "/fish/motor/state_measured")
    # Every command and measurement reached the recorder (best effort would have been allowed to lose some).
    assert _count(replayed, "/fish/reel/command") == _count(source, "/fish/reel/command")
    assert _count(replayed, "/fish/motor/state_measured") == _count(source, "/fish/motor/state_measured")
    k2 = params.pes_stiffness
    real = tune(fish, F_HZ, k2).aes_stiffness_optimal
    own = tune(params, F_HZ, k2).aes_stiffness_optimal
    assert report["power_source"] == "measured"
    assert report["aes_stiffness_optimal"] == pytest.approx(real, rel=0.02)
    # Offline, the twin's recording of the replay: the measured analysis is the source bag's (the same
    # messages, by their stamps), and the twin's own tail and motor give the twin's model.
    from_source = analyze_measured_bag(source, skip_s=2.0).summary["aes_stiffness_optimal"]
    from_replay = analyze_measured_bag(replayed, skip_s=2.0).summary["aes_stiffness_optimal"]
    twin_model = analyze_bag(replayed, skip_s=2.0).summary["aes_stiffness_optimal"]
    print(f"κ1*: live {report['aes_stiffness_optimal']:.4f}, source bag {from_source:.6f}, replay's bag "
          f"{from_replay:.6f}, real fish {real:.4f}; the twin's own {twin_model:.6f} (model {own:.6f}); {done}")
    assert from_replay == pytest.approx(from_source, rel=1e-9)
    assert from_source == pytest.approx(real, rel=0.02)
    assert twin_model == pytest.approx(own, rel=1e-3)



def test_a_replay_four_times_faster_loses_nothing(params: FishParams, monkeypatch, tmp_path: Path) -> None:
    """At rate 4 the graph falls behind the player on 2 cores. The player runs at most max_lead (4000) commands
    ahead of what the twin has handled, so no queue overflows (a CI run without it lost 311 commands of
    tail_dynamics' queue), and waits for the twin to have handled every command (its /diagnostics) before it
    is done, so the stop cuts nothing off."""
    domain = private_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    source, replayed = tmp_path / "real_fish", tmp_path / "twin_on_it"
    write_real_fish_bag(source, real_fish(params), measured="state", seconds=6.0)
    with running_graph(domain, "--play", str(source), "--record", str(replayed),
                       "--param", "bag_player:rate:=4.0") as graph:
        stopped = graph.wait_for_line(r"\[run_twin\] stopped; exit codes", 90)
        assert stopped, graph.output()
        done = graph.wait_for_line(r"play done:", 5)
        accepted = graph.wait_for_line(r"tail_dynamics accepted \d+ commands", 5)
        published = graph.wait_for_line(r"motor_power published \d+ samples", 5)
        assert graph.proc.wait(30) == 0
    commands = _count(source, "/fish/reel/command")
    refused = commands - int(re.search(r"accepted (\d+)", accepted).group(1))
    print(f"rate 4: {commands} commands played, {refused} refused (the recording's repeats and swaps); {published}"
          f"; {done}")
    assert done is not None and re.search(r"held \d+ times, [\d.]+ s in all, for the twin", done)
    assert 0 < refused < 0.03 * commands
    # The bag's stamps are from 2023: motor_power tells the clock offset instead of a latency.
    assert "no latency: receive time − command stamp is +" in published
    assert int(re.search(r"published (\d+) samples", published).group(1)) == commands - refused
    assert _count(replayed, "/fish/reel/command") == commands
    assert _count(replayed, "/fish/motor/state") == commands - refused
    assert (analyze_measured_bag(replayed, skip_s=2.0).summary["aes_stiffness_optimal"]
            == pytest.approx(analyze_measured_bag(source, skip_s=2.0).summary["aes_stiffness_optimal"], rel=1e-9))
