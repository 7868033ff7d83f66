"""Sim mode's lockstep, the commander side: how far the commands may run ahead (pure logic).

Consumers acknowledge the newest command stamp they have handled. The commander may publish a
command stamped t only if t ≤ (slowest live consumer's ack) + ``window_ns``, and, for a real-time
factor F > 0, only if t ≤ F × (wall time since the start): so the graph never loses a command,
and goes as fast as its slowest consumer when F = 0 ("max"). It starts once every required
consumer has been heard (and ``settle_s`` more). A consumer silent for ``silence_s`` of wall time is lost: with
``pause`` the graph waits until it is back (a respawned consumer resumes after the slowest ack,
:meth:`LockstepGate.resume_ns`), with ``continue`` it goes on without it. Any other node that acks joins. Times:
stamps in integer ns, wall time in s (monotonic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["Consumer", "LockstepGate"]


@dataclass
class Consumer:
    """One consumer: its newest ack [ns] and when it was last heard [s, wall]."""

    ack_ns: int
    heard_s: float
    lost: bool = False


@dataclass
class LockstepGate:
    """Which command stamps may go out now (see the module docstring)."""

    required: frozenset[str]
    window_ns: int
    real_time_factor: float              # 0 = as fast as the consumers allow
    pause_on_loss: bool = True
    silence_s: float = 1.0
    settle_s: float = 0.3                # after the last required consumer is heard, before the first command
    consumers: dict[str, Consumer] = field(default_factory=dict)
    all_heard_s: float | None = None
    started_s: float | None = None       # wall time of the first command
    newest_ns: int = 0                   # newest stamp published

    def ack(self, name: str, stamp_ns: int, now_s: float) -> bool:
        """A consumer's ack; True if it (re)joined, i.e. the gate may open further."""
        c = self.consumers.get(name)
        if c is None or c.lost:
            # A consumer that (re)joins cannot get older commands: it counts from the newest.
            self.consumers[name] = Consumer(max(stamp_ns, self.newest_ns), now_s)
            if self.all_heard_s is None and not self.waiting_for:
                self.all_heard_s = now_s
            return True
        c.ack_ns = max(c.ack_ns, stamp_ns)
        c.heard_s = now_s
        return False

    def check(self, now_s: float) -> list[str]:
        """Mark consumers silent for ``silence_s`` as lost; the names newly lost."""
        lost = []
        for name, c in self.consumers.items():
            if not c.lost and now_s - c.heard_s > self.silence_s:
                c.lost = True
                lost.append(name)
        return lost

    @property
    def waiting_for(self) -> list[str]:
        """Required consumers not heard yet, or lost while the graph pauses for them."""
        missing = [n for n in sorted(self.required) if n not in self.consumers]
        if self.pause_on_loss:
            missing += [n for n, c in sorted(self.consumers.items()) if c.lost]
        return missing

    def limit_ns(self, now_s: float) -> float:
        """The newest stamp [ns] that may be published now (−inf while waiting)."""
        if self.waiting_for:
            return -math.inf
        if self.started_s is None:
            # Let the writers match the readers that just declared themselves (both sides of
            # discovery) before the first command: a command sent earlier could miss one.
            if self.all_heard_s is None:
                self.all_heard_s = now_s
            if now_s - self.all_heard_s < self.settle_s:
                return -math.inf
            self.started_s = now_s
        live = [c.ack_ns for c in self.consumers.values() if not c.lost]
        limit = float(min(live) + self.window_ns) if live else math.inf
        if self.real_time_factor > 0:
            limit = min(limit, self.real_time_factor * (now_s - self.started_s) * 1e9)
        return limit

    def resume_ns(self, name: str) -> int:
        """Where a replacement of the lost consumer ``name`` resumes [ns]: the oldest of its acks and the live ones.

        A killed consumer may have acked stamps whose outputs never reached the consumers
        downstream of it (kill -9 drops what its writers still held); those downstream ack what
        they received (the recorder acks motor/state), so resuming after the slowest ack leaves
        no gap, and repeats only what was in flight.
        """
        acks = [c.ack_ns for n, c in self.consumers.items() if n == name or not c.lost]
        return min(acks) if acks else self.newest_ns

    def slowest_ns(self) -> int:
        """The slowest live consumer's ack [ns] (the newest stamp if there is none)."""
        live = [c.ack_ns for c in self.consumers.values() if not c.lost]
        return min(live) if live else self.newest_ns
