"""When a recorder should give up on its transport: the deafness rule of ``bag_recorder`` (pure logic).

After a kill -9, Fast DDS's shared memory sometimes leaves a respawned recorder matched but deaf
to some publishers (it hears tail_dynamics, not the commander or motor_power). Nothing in the
graph reports that; only the recorder can see it, from what it has recorded. Each watchdog tick
gives :meth:`DeafWatch.tick` the counts so far; it answers True once the recorder has been deaf
for ``timeout_s`` without a break. Deaf means any of:

- nothing recorded from other processes although /diagnostics has other publishers (every node
  reports at 1 Hz; the recorder's own status reaches it in-process, so it does not count: a CI
  run had a respawned recorder that heard only itself for 60 s);
- no command recorded although tail_dynamics reports (in the recorded /diagnostics) that it
  accepts commands;
- one topic of the chain reel/command → tail/joint_states → motor/state got nothing since the
  last tick although it has publishers, while another one of them grew: each is published per
  message of the one before it, so one cannot flow while the other, published, is silent.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

__all__ = ["DeafWatch"]


@dataclass
class DeafWatch:
    """Deafness over time (see the module docstring). Times in s (monotonic)."""

    timeout_s: float
    chain_counts: list[int] = field(default_factory=list)
    since_s: float | None = None          # start of the current deaf stretch

    def tick(self, now_s: float, *, chain_counts: Sequence[int], chain_published: Sequence[bool], total: int,
             diagnostics_published: bool, tail_accepting: bool) -> bool:
        """Whether the recorder has now been deaf for ``timeout_s``.

        ``chain_counts``: messages recorded so far per chain topic; ``chain_published``: whether
        each has publishers in the graph; ``total``: messages recorded from other processes;
        ``diagnostics_published``: another node publishes /diagnostics; ``tail_accepting``:
        tail_dynamics' accepted-command count grew since the recorder started.
        """
        last = self.chain_counts or [0] * len(chain_counts)
        grew = [n > m for n, m in zip(chain_counts, last, strict=True)]
        self.chain_counts = list(chain_counts)
        no_commands = bool(chain_counts) and chain_counts[0] == 0 and tail_accepting
        silent = total == 0 and diagnostics_published
        lopsided = any(grew) and any(not g and p for g, p in zip(grew, chain_published, strict=True))
        if not (no_commands or silent or lopsided):
            self.since_s = None
            return False
        if self.since_s is None:
            self.since_s = now_s
        return now_s - self.since_s >= self.timeout_s

    def reset(self) -> None:
        """Not deaf now (sim mode, or the watch is off): the next stretch starts afresh."""
        self.since_s = None
