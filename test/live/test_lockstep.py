"""The lockstep gate: commands never run more than the window ahead of the slowest consumer."""

from __future__ import annotations

import math

from fish_twin.live.lockstep import LockstepGate

MS = 1_000_000


def gate(**kw: object) -> LockstepGate:
    args: dict = {"required": frozenset({"tail", "motor"}), "window_ns": 200 * MS, "real_time_factor": 0.0,
                  "settle_s": 0.0}
    args.update(kw)
    return LockstepGate(**args)


def test_nothing_goes_out_until_every_required_consumer_is_heard() -> None:
    g = gate()
    assert g.limit_ns(0.0) == -math.inf and g.waiting_for == ["motor", "tail"]
    g.ack("tail", 0, 0.0)
    assert g.limit_ns(0.0) == -math.inf
    g.ack("motor", 0, 0.1)
    assert g.limit_ns(0.1) == 200 * MS


def test_the_slowest_consumer_sets_the_window_and_others_join() -> None:
    g = gate()
    g.ack("tail", 0, 0.0)
    g.ack("motor", 0, 0.0)
    g.newest_ns = 200 * MS
    g.ack("tail", 150 * MS, 0.1)
    g.ack("motor", 90 * MS, 0.1)
    assert g.limit_ns(0.1) == 290 * MS
    g.ack("user_node", 50 * MS, 0.2)                        # a node that acks joins ...
    assert g.limit_ns(0.2) == 290 * MS                       # ... from the newest command, not behind it
    g.ack("user_node", 210 * MS, 0.3)
    g.ack("motor", 220 * MS, 0.3)
    assert g.limit_ns(0.3) == 350 * MS                       # tail is the slowest now


def test_a_silent_consumer_pauses_the_graph_until_it_is_back() -> None:
    g = gate()
    g.ack("tail", 0, 0.0)
    g.ack("motor", 0, 0.0)
    g.newest_ns = 100 * MS
    g.ack("tail", 100 * MS, 1.2)
    assert g.check(1.2) == ["motor"]                         # silent for 1.2 s > 1 s
    assert g.limit_ns(1.2) == -math.inf and g.waiting_for == ["motor"]
    g.ack("motor", 0, 2.0)                                   # respawned: it has handled nothing yet
    assert g.limit_ns(2.0) == 300 * MS                       # counts from the newest command


def test_continue_drops_a_silent_consumer_and_the_factor_paces() -> None:
    g = gate(pause_on_loss=False, real_time_factor=2.0)
    g.ack("tail", 0, 0.0)
    g.ack("motor", 0, 0.0)
    assert g.limit_ns(0.0) == 0.0                            # the pace starts at the first command
    g.ack("tail", 5_000 * MS, 1.5)
    g.check(1.5)
    assert g.limit_ns(1.5) == 3_000 * MS                    # 2 × 1.5 s of wall time, motor left out


def test_the_first_command_waits_for_discovery_to_settle() -> None:
    g = gate(settle_s=0.3)
    g.ack("tail", 0, 0.0)
    g.ack("motor", 0, 1.0)
    assert g.limit_ns(1.1) == -math.inf and g.started_s is None
    assert g.limit_ns(1.31) == 200 * MS and g.started_s == 1.31


def test_a_replacement_resumes_after_the_slowest_ack_so_nothing_in_flight_is_lost() -> None:
    """motor_power acked 400 ms but the recorder downstream had only 390 ms of its output when
    kill -9 dropped the rest: the replacement must redo (390, 400]. A consumer lost long ago
    (continue mode) does not drag the point back."""
    g = gate(pause_on_loss=False)
    for name, ack in (("tail", 0), ("motor", 0), ("recorder", 0), ("old", 0)):
        g.ack(name, ack, 0.0)
    g.check(5.0)                                        # everybody silent: all lost
    for name, ack in (("tail", 500 * MS), ("motor", 400 * MS), ("recorder", 390 * MS)):
        g.ack(name, 0, 5.0)                             # rejoin ...
        g.ack(name, ack, 5.1)                           # ... and run on; "old" stays lost at 0
    assert g.check(5.2) == []
    g.ack("tail", 500 * MS, 6.4)
    g.ack("recorder", 390 * MS, 6.4)                    # motor_power falls silent after 5.1 s
    assert g.check(6.5) == ["motor"]
    assert g.resume_ns("motor") == 390 * MS
    g.ack("recorder", 395 * MS, 6.6)
    assert g.resume_ns("motor") == 395 * MS
