"""LeadGate: a playback faster than its consumer is held so the consumer's queue never overflows."""

from __future__ import annotations

from collections import deque

import pytest

from fish_twin.live.lead import LeadGate


def _replay(max_lead: int, *, messages: int = 6000, rate_hz: float = 4000.0, take_hz: float = 600.0,
            depth: int = 5000, report_s: float = 1.0, dt: float = 1e-4) -> tuple[list[int], float, int]:
    """A player at ``rate_hz`` into one consumer that takes ``take_hz`` from a keep-last queue of ``depth``
    (full: the oldest is dropped, as a DDS keep-last reader does) and reports its count every ``report_s``.

    Returns what the consumer took (message numbers), the wall time to take the last, and the most the
    queue ever held.
    """
    gate = LeadGate(max_lead, {0: ["consumer"]})
    gate.report("consumer", 0, 0.0)
    gate.start()
    queue: deque[int] = deque()
    taken: list[int] = []
    sent, due, credit, most, last_take = 0, 0.0, 0.0, 0, 0.0
    waiting: float | None = None                          # since when the next message is held
    next_report, t = report_s, 0.0
    while (sent < messages or queue) and t < 100.0:
        t += dt
        due += rate_hz * dt
        while sent < messages and sent < due:
            if gate.holder(0, sent, t, t if waiting is None else waiting) is not None:
                waiting = t if waiting is None else waiting
                break
            waiting = None
            if len(queue) == depth:
                queue.popleft()                                  # keep-last: the oldest unread is lost
            queue.append(sent)
            sent += 1
        most = max(most, len(queue))
        credit = min(credit + take_hz * dt, 1.0 + take_hz * dt)
        while credit >= 1.0 and queue:
            taken.append(queue.popleft())
            credit -= 1.0
            last_take = t
        if t >= next_report:
            gate.report("consumer", len(taken), t)
            next_report += report_s
    return taken, last_take, most


def test_a_consumer_slower_than_the_playback_loses_nothing_and_is_kept_busy() -> None:
    unlimited, _, most_unlimited = _replay(0)
    taken, took_s, most = _replay(4000)
    print(f"unlimited: {len(unlimited)} of 6000 taken, queue up to {most_unlimited}; max_lead 4000: {len(taken)} "
          f"taken in {took_s:.2f} s (6000 at 600 Hz: 10 s), queue up to {most}")
    assert len(unlimited) < 6000                      # the gate is what keeps them: without it the queue overflows
    assert taken == list(range(6000))                 # every message, in order
    assert most <= 4000
    # The consumer never waits for the player: the hold releases within a report of the queue running low.
    assert took_s == pytest.approx(6000 / 600.0, abs=0.1)


def test_a_consumer_faster_than_the_playback_never_holds_it() -> None:
    taken, took_s, most = _replay(4000, rate_hz=1000.0, take_hz=3000.0)
    assert taken == list(range(6000)) and most < 10
    assert took_s == pytest.approx(6.0, abs=0.01)


def test_counts_from_the_start_of_the_playback() -> None:
    gate = LeadGate(10, {0: ["a", "b"]})
    gate.report("a", 500, 0.0)                        # took 500 messages of something before the playback
    gate.start()
    gate.report("b", 3, 0.5)                          # first heard during the playback: counted from 0
    assert gate.taken("a") == 0 and gate.taken("b") == 3
    assert gate.holder(0, 9, 1.0, 1.0) is None
    assert gate.holder(0, 10, 1.0, 1.0) == "a"
    gate.report("a", 505, 1.1)
    assert gate.holder(0, 13, 1.2, 1.2) == "b"        # a: 13 − 5 < 10; b: 13 − 3 = 10
    gate.report("a", 2, 1.3)                          # a restarted: what it took stays taken
    assert gate.taken("a") == 5
    gate.report("a", 4, 1.4)
    assert gate.taken("a") == 7
    assert gate.holder(0, 12, 1.5, 1.5) is None and gate.holder(1, 10**6, 1.5, 1.5) is None   # no takers of 1


def test_a_counter_that_stalls_while_waited_on_is_left_out() -> None:
    gate = LeadGate(10, {0: ["stuck", "busy"]}, stall_s=5.0)
    gate.report("stuck", 0, 0.0)
    gate.report("busy", 0, 0.0)
    gate.start()
    # idle before the wait (both unchanged since 0 s): the wait's own start counts, not the last change
    assert gate.holder(0, 10, 100.0, 100.0) == "stuck"
    assert gate.holder(0, 10, 104.9, 100.0) == "stuck" and gate.dropped == []
    gate.report("busy", 3, 103.0)                             # moving: waited on as long as it moves
    assert gate.holder(0, 13, 105.1, 100.0) == "busy"        # stuck left out (5.1 s still); busy 2.1 s
    assert gate.dropped == ["stuck"]
    assert gate.holder(0, 13, 107.9, 100.0) == "busy"
    assert gate.holder(0, 13, 108.1, 100.0) is None and gate.dropped == ["stuck", "busy"]


def test_no_limit() -> None:
    gate = LeadGate(0, {0: ["a"]})
    gate.report("a", 0, 0.0)
    gate.start()
    assert gate.holder(0, 10**9, 1.0, 1.0) is None
