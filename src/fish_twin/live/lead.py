"""How far a bag's playback may run ahead of the graph that takes it (pure logic).

The player knows how many messages of each topic it has published. The graph's nodes report, once
a second on ``/diagnostics``, counters of what they have taken: tail_dynamics the commands it has
handled, motor_power its samples, bag_recorder the messages it has written per topic. A message of
a topic may go out only while, for every live counter that takes the topic,

    published − (counter − its value when the playback started) < ``max_lead``.

A report is older than the counter it reports, so the count read is never above what the node has
really taken, and no node's queue of the topic ever holds ``max_lead`` messages or more: under the
twin's queue depth (5000, :func:`fish_twin.nodes.qos.reliable_qos`), a replay faster than the
graph waits for it instead of overflowing a queue, which drops its oldest messages (a ×4 replay in
CI lost 311 commands so). A counter that has not moved for ``stall_s`` while the playback waits on
it is left out from then on: its node is gone, stuck, or does not take the topic. A counter that
falls (its node restarted) goes on from where it was. Times: wall seconds (monotonic).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

__all__ = ["LeadGate"]


@dataclass
class _Counter:
    value: int                 # as last reported
    base: int                  # value − base = messages taken since the playback started
    changed_s: float           # when the value last changed (or was first heard)


@dataclass
class LeadGate:
    """Which topics' next message may go out now (see the module docstring).

    ``takers``: topic index → the names of the counters that take that topic. ``max_lead`` 0: no limit.
    """

    max_lead: int
    takers: Mapping[int, Sequence[str]]
    stall_s: float = 5.0
    started: bool = False
    dropped: list[str] = field(default_factory=list)     # counters left out (stalled while waited on)
    _counters: dict[str, _Counter] = field(default_factory=dict)

    def report(self, name: str, value: int, now_s: float) -> None:
        """A node's counter ``name`` reads ``value`` (messages taken since the node started)."""
        c = self._counters.get(name)
        if c is None:
            # heard before the playback: counted from its value then (start()); heard only later: from 0
            self._counters[name] = _Counter(value, value if not self.started else 0, now_s)
            return
        if value < c.value:
            c.base += value - c.value           # restarted from 0: taken so far stays taken
        if value != c.value:
            c.value, c.changed_s = value, now_s

    def start(self) -> None:
        """The playback starts: counters count from their values now."""
        self.started = True
        for c in self._counters.values():
            c.base = c.value

    def taken(self, name: str) -> int | None:
        """Messages counter ``name`` has taken since the playback started; None if not heard."""
        c = self._counters.get(name)
        return None if c is None else c.value - c.base

    def holder(self, index: int, published: int, now_s: float, waiting_since_s: float) -> str | None:
        """The counter that holds the next message of topic ``index`` (``published`` out so far), or None.

        ``waiting_since_s``: when the playback began to wait for this message (``now_s`` if it has not).
        A counter that has not moved since then, nor for ``stall_s`` before now, is left out (:attr:`dropped`).
        """
        if self.max_lead <= 0:
            return None
        for name in self.takers.get(index, ()):
            c = self._counters.get(name)
            if c is None or name in self.dropped:
                continue
            if published - (c.value - c.base) < self.max_lead:
                continue
            if now_s - max(c.changed_s, waiting_since_s) > self.stall_s:
                self.dropped.append(name)
                continue
            return name
        return None
