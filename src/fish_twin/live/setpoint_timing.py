"""When a κ1 setpoint takes effect in the stream: at its arrival, in the stream's own time (pure logic).

A setpoint of the variable-stiffness AES (``tuner/aes_stiffness_command``, std_msgs/Float64,
unstamped) is decided from the command stream and reaches motor_power a few ms later, as the
tail states do. On a busy machine motor_power's input, the tail states, can lag behind by tens
of ms while the setpoint does not: installed on arrival, it would act on states stamped before
it was decided — on the past (a CI run under load: +8 % peak power, +3 % power variance
against the offline run of the same profile).

:class:`SetpointTiming` maps the arrival onto the stream's time by the *lag floor*: the smallest
receive − stamp of the tail states over the last one to two ``window_s`` (the transport's own
delay and any offset between the stamps' clock and the node's, without the backlog). A
setpoint arriving at receive time r then takes effect from the first state stamped at or after
r − floor, as on a real fish, where the actuator acts when the setpoint arrives. A stamped
setpoint (:meth:`SetpointTiming.stamped`, the stamp of the command it was decided at) needs no
floor: it takes effect from the first state stamped after it, as offline, even when its sender
lagged (under load the scheduler's own lag, which no floor sees, left the live power variance
2 % and the peak power 8 % off the offline run's). Before any state (no floor yet) a setpoint
applies at once; after a restart of the stream (:meth:`restart`)
or when held longer than ``max_hold_s`` of receive time, it applies with the next state.
All times are integer nanoseconds.
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

__all__ = ["LagFloor", "SetpointTiming"]


class LagFloor:
    """The smallest receive − stamp [ns] over the last one to two blocks of ``window_ns`` of receive time."""

    def __init__(self, window_ns: int) -> None:
        if window_ns <= 0:
            raise ValueError(f"window_ns must be > 0, got {window_ns}")
        self.window_ns = window_ns
        self._block_start: int | None = None
        self._current: int | None = None      # min of the block under way
        self._previous: int | None = None     # min of the block before it

    def add(self, stamp_ns: int, receive_ns: int) -> None:
        """A state stamped ``stamp_ns`` was received at ``receive_ns``."""
        if self._block_start is None or receive_ns - self._block_start >= self.window_ns:
            self._previous, self._current, self._block_start = self._current, None, receive_ns
        lag = receive_ns - stamp_ns
        if self._current is None or lag < self._current:
            self._current = lag

    @property
    def value(self) -> int | None:
        """The floor [ns], or None before the first state."""
        known = [v for v in (self._current, self._previous) if v is not None]
        return min(known) if known else None

    def reset(self) -> None:
        """Forget the history (a new stream, perhaps on another clock)."""
        self._block_start = self._current = self._previous = None


class _Held(NamedTuple):
    effective_ns: int     # first stamp it applies to
    arrival_ns: int       # receive time
    value: float          # κ1 [N m]


class SetpointTiming:
    """Holds each setpoint until the tail state it belongs to (see the module docstring)."""

    def __init__(self, window_s: float = 2.0, max_hold_s: float = 5.0) -> None:
        self.floor = LagFloor(round(window_s * 1e9))
        self.max_hold_ns = round(max_hold_s * 1e9)
        self._held: deque[_Held] = deque()
        self.held_total = 0               # setpoints that waited for their state

    def setpoint(self, value: float, arrival_ns: int) -> float | None:
        """A setpoint ``value`` [N m] arrived at ``arrival_ns``: the value to install now, or None (held)."""
        floor = self.floor.value
        if floor is None:
            return value
        self._held.append(_Held(arrival_ns - floor, arrival_ns, value))
        self.held_total += 1
        return None

    def stamped(self, value: float, stamp_ns: int, arrival_ns: int) -> float | None:
        """A setpoint ``value`` [N m] decided at ``stamp_ns``: the value to install now, or None.

        Held, it is installed before the first state stamped after ``stamp_ns``.
        """
        if self.floor.value is None:
            return value
        self._held.append(_Held(stamp_ns + 1, arrival_ns, value))
        self.held_total += 1
        return None

    def state(self, stamp_ns: int, receive_ns: int) -> float | None:
        """A tail state stamped ``stamp_ns`` arrived at ``receive_ns``: the setpoint to install before it, or None.

        When several are due, the newest wins (the older ones would act on no state).
        """
        self.floor.add(stamp_ns, receive_ns)
        due: float | None = None
        while self._held and (self._held[0].effective_ns <= stamp_ns
                              or receive_ns - self._held[0].arrival_ns > self.max_hold_ns):
            due = self._held.popleft().value
        return due

    @property
    def pending(self) -> int:
        """Setpoints waiting for their state."""
        return len(self._held)

    def restart(self) -> None:
        """The stream restarted (perhaps on another clock): forget the lag; held setpoints apply with the next state."""
        self.floor.reset()
        self._held = deque(_Held(-(1 << 62), h.arrival_ns, h.value) for h in self._held)

    def clear(self) -> None:
        """Drop the held setpoints (a stiffness set by parameter wins over older setpoints)."""
        self._held.clear()
