"""SetpointTiming: a κ1 setpoint acts from the tail state current at its arrival, never on a backlog."""

from __future__ import annotations

import pytest

from fish_twin.live.setpoint_timing import LagFloor, SetpointTiming

MS = 1_000_000
PERIOD = 2 * MS                  # a 500 Hz stream


def feed(timing: SetpointTiming, first: int, count: int, lag: int) -> list[float | None]:
    """States stamped first, first + PERIOD, …, each received ``lag`` ns after its stamp."""
    return [timing.state(first + k * PERIOD, first + k * PERIOD + lag) for k in range(count)]


def test_before_any_state_a_setpoint_applies_at_once() -> None:
    timing = SetpointTiming()
    assert timing.setpoint(3.5, 10 * MS) == 3.5
    assert timing.pending == 0


def test_a_setpoint_waits_for_the_state_current_at_its_arrival_not_for_the_backlog() -> None:
    timing = SetpointTiming()
    assert feed(timing, 0, 500, 1 * MS) == [None] * 500          # 1 s at a 1 ms transport delay
    # The node falls behind: the next 100 states (200 ms of stream) arrive 150 ms late. A setpoint
    # arrives with the 11th (receive time 1.170 s, while the state of 1.020 s is handled): it
    # belongs to the first state stamped from 1.169 s on.
    backlog = [(1000 * MS + k * PERIOD) for k in range(100)]
    arrival = backlog[10] + 150 * MS
    got = []
    for k, stamp in enumerate(backlog):
        if k == 10:
            assert timing.setpoint(4.25, arrival) is None          # held
        got.append(timing.state(stamp, stamp + 150 * MS))
    first = next(k for k, v in enumerate(got) if v is not None)
    assert got[first] == 4.25 and backlog[first - 1] < arrival - 1 * MS <= backlog[first] == 1170 * MS
    assert all(v is None for v in got[:first]) and all(v is None for v in got[first + 1:])
    assert timing.pending == 0 and timing.held_total == 1


def test_a_setpoint_held_too_long_applies_with_the_next_state() -> None:
    # The stream goes on from stamps far back (another clock): the setpoint's state never comes.
    timing = SetpointTiming(max_hold_s=1.0)
    feed(timing, 0, 100, 1 * MS)
    assert timing.setpoint(2.0, 300 * MS) is None
    assert timing.state(5 * MS, 900 * MS) is None                 # held 0.6 s: still waiting
    assert timing.state(7 * MS, 1301 * MS) == 2.0                 # held 1.001 s: applies


def test_after_a_restart_of_the_stream_held_setpoints_apply_with_the_next_state() -> None:
    timing = SetpointTiming()
    feed(timing, 0, 100, 1 * MS)
    assert timing.setpoint(2.0, 300 * MS) is None
    timing.restart()
    assert timing.floor.value is None
    assert timing.state(5 * MS, 310 * MS) == 2.0                  # a new stream from 5 ms
    assert timing.setpoint(2.5, 311 * MS) is None                 # the new stream's lag: 305 ms
    assert timing.state(7 * MS, 312 * MS) == 2.5


def test_of_several_setpoints_due_together_the_newest_wins() -> None:
    timing = SetpointTiming()
    feed(timing, 0, 10, 1 * MS)
    for k, value in enumerate((1.0, 2.0, 3.0)):
        assert timing.setpoint(value, (30 + k) * MS) is None
    assert timing.state(28 * MS, 60 * MS) is None                 # before all three (effective 29–31 ms)
    assert timing.state(40 * MS, 61 * MS) == 3.0
    assert timing.pending == 0


def test_clear_drops_the_held_setpoints() -> None:
    timing = SetpointTiming()
    feed(timing, 0, 10, 1 * MS)
    timing.setpoint(1.0, 30 * MS)
    timing.clear()
    assert timing.pending == 0 and timing.state(40 * MS, 41 * MS) is None


def test_the_lag_floor_is_the_smallest_lag_of_the_last_one_to_two_windows() -> None:
    floor = LagFloor(window_ns=1000 * MS)
    assert floor.value is None
    for k in range(1000):                                         # 2 s at 1 ms, one late state at 50 ms
        floor.add(k * PERIOD, k * PERIOD + (50 * MS if k == 300 else 1 * MS))
    assert floor.value == 1 * MS
    for k in range(1000, 3000):                                   # the lag grows to 20 ms for 4 s
        floor.add(k * PERIOD, k * PERIOD + 20 * MS)
    assert floor.value == 20 * MS                                 # the 1 ms of the past is forgotten
    floor.add(3000 * PERIOD, 3000 * PERIOD + 3 * MS)              # a smaller lag counts at once
    assert floor.value == 3 * MS
    floor.reset()
    assert floor.value is None
    with pytest.raises(ValueError, match="window_ns"):
        LagFloor(0)


def test_a_stamped_setpoint_acts_from_the_state_after_its_stamp_however_late_it_came() -> None:
    # The sender lagged: a setpoint decided at the command of 1.020 s arrives 60 ms late, while
    # the states are received 1 ms after their stamps. The unstamped rule (arrival − floor) would
    # install it from the state of 1.080 s, 29 states late; the stamped one from 1.022 s.
    timing = SetpointTiming()
    assert timing.stamped(3.0, 0, 0) == 3.0                       # no state yet: at once
    feed(timing, 0, 500, 1 * MS)
    decided = 1020 * MS
    assert timing.stamped(4.25, decided, decided + 60 * MS) is None
    got = feed(timing, 1000 * MS, 40, 1 * MS)
    first = next(k for k, v in enumerate(got) if v is not None)
    assert got[first] == 4.25 and 1000 * MS + first * PERIOD == decided + PERIOD
    unstamped = SetpointTiming()
    feed(unstamped, 0, 500, 1 * MS)
    assert unstamped.setpoint(4.25, decided + 60 * MS) is None
    late = next(k for k, v in enumerate(feed(unstamped, 1000 * MS, 60, 1 * MS)) if v is not None)
    assert 1000 * MS + late * PERIOD == decided + 60 * MS            # the first at or after 1.079 s
