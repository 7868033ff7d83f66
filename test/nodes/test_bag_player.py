"""bag_player in-process: every message published as recorded, paced, paused and resumed, restamped."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from fish_twin.nodes.bag_player import BagPlayer, _behind
from fish_twin.nodes.qos import reliable_qos

from ..bag.test_playback import T0_NS, write_small_bag
from ..ros_helpers import header_stamp_ns, ros_context, spin_until

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


def _player(context, bag: Path, **params) -> BagPlayer:
    overrides = [Parameter("bag", value=str(bag)), Parameter("await_subscribers", value=1),
                 *(Parameter(k, value=v) for k, v in params.items())]
    return BagPlayer(context=context, parameter_overrides=overrides, namespace="/fish")


def _call(executor, node: Node, name: str) -> Trigger.Response:
    client = node.create_client(Trigger, name)
    assert spin_until(executor, client.service_is_ready, 15)
    future = client.call_async(Trigger.Request())
    assert spin_until(executor, future.done, 15)
    return future.result()


def _stamp_probe(context, executor) -> tuple[Node, list[int]]:
    """A node that keeps the header stamp [ns] of every /fish/reel/command it gets."""
    probe = Node("probe", context=context)
    got: list[int] = []
    probe.create_subscription(JointState, "/fish/reel/command", lambda m: got.append(header_stamp_ns(m)),
                              reliable_qos(), raw=True)
    executor.add_node(probe)
    return probe, got


def test_plays_every_message_as_recorded_at_its_pace(tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "bag")
    with ros_context() as (context, executor, _):
        probe = Node("probe", context=context)
        got: list[tuple[float, bytes]] = []
        power: list[float] = []
        probe.create_subscription(JointState, "/fish/reel/command", lambda m: got.append((time.monotonic(), m)),
                                  reliable_qos(), raw=True)
        probe.create_subscription(Float64, "/fish/motor/power_measured", lambda m: power.append(m.data),
                                  reliable_qos())
        executor.add_node(probe)
        player = _player(context, bag, rate=2.0, start_paused=True, exit_when_done=False)
        executor.add_node(player)
        # Paused from the start: nothing comes until ~/resume, then the whole recording at ×2.
        assert spin_until(executor, lambda: player._pubs[0].get_subscription_count() > 0, 15)
        executor.spin_once(timeout_sec=0.3)
        assert got == []
        assert _call(executor, probe, "/fish/bag_player/resume").success
        assert spin_until(executor, lambda: player.done and len(got) == 220 and len(power) == 100, 30)
    assert [header_stamp_ns(raw) for _, raw in got][::11] == [T0_NS - 500_000_000 + k * 100_000_000
                                                             for k in range(20)]     # stamps as recorded
    assert power == [float(k) for k in range(0, 200, 2)]
    # 1.99 recorded seconds at ×2: ~1 s between the first and the last command (a wide bound: a busy host)
    assert 0.8 < got[-1][0] - got[0][0] < 2.0


def test_pause_holds_the_stream_and_resume_continues_it(tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "bag")
    with ros_context() as (context, executor, _):
        probe, got = _stamp_probe(context, executor)
        player = _player(context, bag, topics="/fish/reel/command:=reel/command", restamp=True,
                         exit_when_done=False)
        executor.add_node(player)
        assert spin_until(executor, lambda: len(got) >= 20, 15)
        assert _call(executor, probe, "/fish/bag_player/pause").success
        assert not _call(executor, probe, "/fish/bag_player/pause").success      # already paused
        spin_until(executor, lambda: False, 0.2)                                  # what was in flight
        held = len(got)
        spin_until(executor, lambda: False, 0.5)
        assert len(got) == held and not player.done
        assert _call(executor, probe, "/fish/bag_player/resume").success
        assert spin_until(executor, lambda: player.done and len(got) == 220, 30)
        status = player.diagnostic_report()
    assert status[2]["state"] == "done" and status[2]["messages_published"] == 220
    # restamp: one shift for all, so the first reads as the wall time it went out and the spacing stays
    recorded = [T0_NS - 500_000_000 + k * 10_000_000 for k in range(200) for _ in range(2 if k % 10 == 0 else 1)]
    shift = got[0] - recorded[0]
    assert abs(got[0] - time.time_ns()) < 30 * 10**9
    assert [s - shift for s in got] == recorded


def test_it_waits_for_the_subscribers_of_each_topic_it_is_told_to(tmp_path: Path) -> None:
    """await_topic_subscribers: the measured power's consumer is matched before the first message, so it
    misses none (the commands' subscriber alone would not hold the start)."""
    bag = write_small_bag(tmp_path / "bag")
    with ros_context() as (context, executor, _):
        probe, got = _stamp_probe(context, executor)
        player = _player(context, bag, rate=4.0, exit_when_done=False,
                         await_topic_subscribers="motor/power_measured=1, motor/unplayed=3")
        executor.add_node(player)
        assert spin_until(executor, lambda: player._pubs[0].get_subscription_count() > 0, 15)
        spin_until(executor, lambda: False, 0.5)
        assert got == [] and player.awaiting() == ["1 more subscriptions on /fish/motor/power_measured"]
        power: list[float] = []
        probe.create_subscription(Float64, "/fish/motor/power_measured", lambda m: power.append(m.data),
                                  reliable_qos())
        assert spin_until(executor, lambda: player.done and len(got) == 220 and len(power) == 100, 30)
    assert power == [float(k) for k in range(0, 200, 2)]


@pytest.mark.parametrize("value", ["motor/power_measured", "motor/power_measured=-1", "=2", "a=b"])
def test_a_malformed_topic_subscriber_count_is_refused_at_start(tmp_path: Path, value: str) -> None:
    with ros_context() as (context, _, _):
        with pytest.raises(ValueError, match="is not TOPIC=N"):
            _player(context, write_small_bag(tmp_path / "bag"), await_topic_subscribers=value)


def _report(pub, **nodes: dict[str, int]) -> None:
    """Publish /diagnostics statuses as the nodes in /fish would, with these values."""
    pub.publish(DiagnosticArray(status=[
        DiagnosticStatus(name=f"/fish/{name}", values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        for name, values in nodes.items()]))


def test_it_is_done_only_once_the_recorder_has_written_what_it_played(tmp_path: Path) -> None:
    """The drain waits for the namespace's bag_recorder (its /diagnostics counts) to hold every message played,
    not only for the twin to have handled them: a message lost on the way comes again at a heartbeat, later
    than the launcher's stop would have been."""
    bag = write_small_bag(tmp_path / "bag")
    with ros_context() as (context, executor, _):
        probe, got = _stamp_probe(context, executor)
        diagnostics = probe.create_publisher(DiagnosticArray, "/diagnostics", 10)
        player = _player(context, bag, rate=4.0, exit_when_done=False)        # commands and measured power
        executor.add_node(player)
        tail = {"commands_accepted": 220, "refused_total": 0}
        assert spin_until(executor, lambda: len(got) == 220 and player.draining, 30)
        for commands, power in ((0, 0), (150, 100), (220, 99)):
            _report(diagnostics, tail_dynamics=tail, bag_recorder={"count /fish/reel/command": commands,
                                                                   "count /fish/motor/power_measured": power})
            spin_until(executor, lambda: False, 0.5)
            assert not player.done, (commands, power)
        # a topic the recorder does not record (here the measured power) is not waited for
        _report(diagnostics, tail_dynamics=tail, bag_recorder={"count /fish/reel/command": 220})
        assert spin_until(executor, lambda: player.done, 10)


def test_a_recorder_that_never_catches_up_holds_it_only_drain_timeout_s(tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "bag")
    with ros_context() as (context, executor, _):
        probe, got = _stamp_probe(context, executor)
        diagnostics = probe.create_publisher(DiagnosticArray, "/diagnostics", 10)
        player = _player(context, bag, rate=4.0, exit_when_done=False, drain_timeout_s=1.0)
        executor.add_node(player)
        assert spin_until(executor, lambda: len(got) == 220 and player.draining, 30)
        # Reported at 10 Hz: a report every spin would keep this thread busy and starve the player's of the GIL
        # (its drain then ended when the test's spin did: 9-28 s).
        probe.create_timer(0.1, lambda: _report(diagnostics, tail_dynamics={"commands_accepted": 220,
                                                                             "refused_total": 0},
                                                bag_recorder={"count /fish/reel/command": 219}))
        # done well before the default drain_timeout_s (60 s) would have let it, and not before its own 1 s
        assert spin_until(executor, lambda: player.done, 30)
        print(f"drain: {player.drain_s[0]:.2f} s for the graph, {player.drain_s[1]:.2f} s for the acknowledgements")
        assert 0.9 <= player.drain_s[0] < 30
    assert _behind(((220, 220, -1), ("/fish/reel/command 219 of 220",)), 220) == (
        "220 of 220 commands handled, 220 accepted, -1 samples published; not recorded yet: /fish/reel/command "
        "219 of 220")


def _held_player(context, executor, tmp_path: Path) -> tuple[Node, list[int], dict[str, int], BagPlayer]:
    """A player with max_lead 50, a probe of its commands' stamps, and a fake tail_dynamics reporting
    ``handled["n"]`` commands handled at 10 Hz from a timer (a report every spin would starve the player's
    thread of the GIL)."""
    probe, got = _stamp_probe(context, executor)
    diagnostics = probe.create_publisher(DiagnosticArray, "/diagnostics", 10)
    handled = {"n": 0}
    probe.create_timer(0.1, lambda: _report(diagnostics, tail_dynamics={"commands_accepted": handled["n"],
                                                                         "refused_total": 0}))
    player = _player(context, write_small_bag(tmp_path / "bag"), rate=4.0, exit_when_done=False, max_lead=50)
    executor.add_node(player)
    return probe, got, handled, player


def test_it_runs_at_most_max_lead_commands_ahead_of_what_the_twin_has_handled(tmp_path: Path) -> None:
    """A twin that falls behind holds the playback (max_lead) instead of losing the oldest commands of its
    queue; a node that stops moving is waited for only 5 s."""
    with ros_context() as (context, executor, _):
        _, got, handled, player = _held_player(context, executor, tmp_path)
        assert spin_until(executor, lambda: len(got) == 50, 15)
        spin_until(executor, lambda: False, 1.0)
        assert len(got) == 50 and player.holds == 1 and not player.draining
        handled["n"] = 120
        assert spin_until(executor, lambda: len(got) == 170, 15)
        spin_until(executor, lambda: False, 1.0)
        assert len(got) == 170 and player.holds == 2 and player.held_s > 0.9      # the first hold, 1 s or more
        # tail_dynamics' count stops moving: after 5 s of waiting on it, the player goes on without it
        start = time.monotonic()
        assert spin_until(executor, lambda: len(got) == 220, 30)
        waited = time.monotonic() - start
        handled["n"] = 220
        assert spin_until(executor, lambda: player.done, 15)
        values = player.diagnostic_report()[2]
    print(f"held {values['held_for_twin']} times, {values['held_for_twin_s']:.2f} s; the stalled count {waited:.2f} s")
    assert 2.5 < waited < 10 and values["held_for_twin"] == 2 and player._lead.dropped == ["tail_dynamics handled"]


def test_a_pause_while_held_for_the_twin_holds_it_once_the_twin_has_caught_up(tmp_path: Path) -> None:
    with ros_context() as (context, executor, _):
        probe, got, handled, player = _held_player(context, executor, tmp_path)
        assert spin_until(executor, lambda: len(got) == 50 and player.holds == 1, 15)
        assert _call(executor, probe, "/fish/bag_player/pause").success
        handled["n"] = 120                       # the twin catches up while paused: nothing goes out
        spin_until(executor, lambda: False, 1.0)
        assert len(got) == 50
        assert _call(executor, probe, "/fish/bag_player/resume").success
        assert spin_until(executor, lambda: len(got) == 170, 15)
        handled["n"] = 220
        assert spin_until(executor, lambda: player.done and len(got) == 220, 15)


def test_a_bad_bag_does_not_start_and_says_why(tmp_path: Path) -> None:
    with ros_context() as (context, _, _):
        with pytest.raises(ValueError, match="does not exist"):
            _player(context, tmp_path / "missing")
        with pytest.raises(ValueError, match="bag is required"):
            BagPlayer(context=context)
        with pytest.raises(ValueError, match="no topic /nope"):
            _player(context, write_small_bag(tmp_path / "bag"), topics="/nope")


def test_a_damaged_bag_plays_what_it_can_and_says_so(tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "bag")
    data = next(bag.glob("*.mcap"))
    raw = bytearray(data.read_bytes())
    middle = len(raw) // 2
    raw[middle:middle + 200] = bytes(b ^ 0x5A for b in raw[middle:middle + 200])
    data.write_bytes(bytes(raw))
    with ros_context() as (context, executor, _):
        player = _player(context, bag, rate=4.0, await_subscribers=0, exit_when_done=False)
        executor.add_node(player)
        assert spin_until(executor, lambda: player.done, 30)
        level, message, values = player.diagnostic_report()
    published, total = values["messages_published"], values["messages_total"]
    damaged = player.diagnostics.refused["short_bag"] + player.diagnostics.refused["unreadable_bag"]
    print(f"damaged bag: {published} of {total} published; {dict(player.diagnostics.refused)}")
    assert published < total and damaged == 1
    assert level == 1 and "could not be read whole" in message          # WARN


def test_loop_plays_the_bag_again_and_restamp_keeps_the_stamps_rising(tmp_path: Path) -> None:
    bag = write_small_bag(tmp_path / "bag")
    with ros_context() as (context, executor, _):
        _, got = _stamp_probe(context, executor)
        player = _player(context, bag, topics="/fish/reel/command:=reel/command", rate=4.0, loop=True,
                         restamp=True, exit_when_done=False)
        executor.add_node(player)
        assert spin_until(executor, lambda: player.passes >= 2 and len(got) >= 2 * 220, 30)
        assert not player.done and player.diagnostic_report()[2]["passes_completed"] >= 2
    spacing = [T0_NS - 500_000_000 + k * 10_000_000 for k in range(200) for _ in range(2 if k % 10 == 0 else 1)]
    first, second = got[:220], got[220:440]
    # each pass is the recording's spacing to the ns, shifted to when it was played: later than the one before
    assert [s - first[0] for s in first] == [s - spacing[0] for s in spacing]
    assert [s - second[0] for s in second] == [s - spacing[0] for s in spacing]
    assert second[0] - first[0] == player._pass_ns > first[-1] - first[0]     # one recorded span later
