"""Sim mode's repeats: a stamped message not after the last one on its topic is dropped (pure logic).

In simulated time the twin's chain topics (reel/command, tail/joint_states, tail/wrench,
motor/state) are stamped on the lockstep grid, so their stamps rise strictly. A node respawned
after kill -9 resumes after the slowest acknowledgement and repeats what its predecessor had
published but not yet acknowledged (at most one burst); the recorder keeps the first copy.
The stamp is read from the raw CDR bytes: a 4-byte encapsulation header (byte 1: 1 = little
endian), then ``header.stamp`` (int32 sec, uint32 nanosec).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable

from fish_twin.interfaces import NS_PER_S

__all__ = ["RepeatFilter", "header_stamp_ns"]


def header_stamp_ns(data: bytes) -> int | None:
    """``header.stamp`` [ns] of a CDR-serialised message that begins with a std_msgs/Header; None if too short."""
    if len(data) < 12:
        return None
    sec, nanosec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return int(sec) * NS_PER_S + int(nanosec)


class RepeatFilter:
    """Which raw messages of the stamped topics to keep (see the module docstring)."""

    def __init__(self, topics: Iterable[str]) -> None:
        self._last: dict[str, int] = {t: -1 for t in topics}
        self.dropped = 0

    def keep(self, topic: str, data: bytes) -> tuple[bool, int | None]:
        """(keep it, its stamp [ns]); a topic not filtered is always kept (stamp None)."""
        last = self._last.get(topic)
        if last is None:
            return True, None
        stamp = header_stamp_ns(data)
        if stamp is None:
            return True, None
        if stamp <= last:
            self.dropped += 1
            return False, stamp
        self._last[topic] = stamp
        return True, stamp
