"""The floor under a window of stamps: the period of a sender whose late messages only go out late.

Each stamp [s] sits at its tick: its place in the window plus the messages counted missing since
the window's first (a late message taken back shares its tick with the one before). A loop under
load sends late, never early, so the lower convex hull of (tick, stamp) lies on the stamps that
went out on time. The period is the median of the hull's edge slopes weighted by the ticks each
edge spans: the edges of a catch-up (slopes below the period) or of a rising lag (above it) span
the ticks the loop was off its schedule, the edges along the on-time stamps (and those bridging a
lag the loop came back from) the rest, so the floor is found wherever in the window the lag is,
as long as the loop was on time for more than half of it (see :mod:`.stream`). The chord between
the vertices nearest ¼ and ¾ of the window, taken before, read 525 Hz for 500 on a controller
whose catch-up filled the window's first quarter.

The window is a ring of two lists (a message costs two stores); the hull is taken on demand
over the lowest stamp of each block of 16 after the window's mean slope is taken out (a shear,
which leaves the hull's vertices where they are), so ~35 points instead of 513.
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["StampFloor"]

BLOCK = 16           # stamps per block whose lowest (sheared) stamp is a hull candidate


class StampFloor:
    """The last ``size`` (stamp [s], missing so far) pairs and the period of their floor."""

    def __init__(self, size: int) -> None:
        self._stamps = [0.0] * size       # lists, not arrays: a Python float stores 10x faster
        self._missing = [0] * size
        self._size = size
        self._next = 0               # where the next pair goes
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def append(self, stamp_s: float, missing: int) -> None:
        """Add a pair, dropping the oldest of a full window."""
        self._stamps[self._next] = stamp_s
        self._missing[self._next] = missing
        self._next = (self._next + 1) % self._size
        if self._count < self._size:
            self._count += 1

    def clear(self, keep_last: bool = False, missing: int | None = None) -> None:
        """Forget the window (all but its newest pair if ``keep_last``).

        ``missing``: the kept pair's count, when the count was revised (gaps taken back).
        """
        if keep_last and self._count:
            last = (self._next - 1) % self._size
            self._stamps[0] = self._stamps[last]
            self._missing[0] = self._missing[last] if missing is None else missing
            self._next, self._count = 1 % self._size, 1
        else:
            self._next = self._count = 0

    def _ordered(self) -> tuple[np.ndarray, np.ndarray]:
        n, size = self._count, self._size
        start = (self._next - n) % size
        order = (start + np.arange(n)) % size
        return np.asarray(self._stamps)[order], np.asarray(self._missing, dtype=float)[order]

    def period_s(self) -> float:
        """The slope of the floor [s per tick] (0 without two ticks)."""
        if self._count < 2:
            return 0.0
        stamps, missing = self._ordered()
        x = np.arange(stamps.size) + (missing - missing[0])
        y = stamps - stamps[0]
        span = float(x[-1])
        if span <= 0:
            return 0.0
        r = y - (float(y[-1]) / span) * x          # the shear: the hull's vertices stay where they are
        blocks = r.size // BLOCK
        lows = np.argmin(r[: blocks * BLOCK].reshape(blocks, BLOCK), axis=1) + BLOCK * np.arange(blocks)
        tail = [blocks * BLOCK + int(np.argmin(r[blocks * BLOCK:]))] if r.size > blocks * BLOCK else []
        picks = sorted({0, r.size - 1, *lows.tolist(), *tail})
        hull = _lower_hull([(float(x[i]), float(y[i])) for i in picks])
        edges = sorted(((y1 - y0) / (x1 - x0), x1 - x0) for (x0, y0), (x1, y1) in itertools.pairwise(hull) if x1 > x0)
        if not edges:
            return 0.0
        half, covered = 0.5 * (hull[-1][0] - hull[0][0]), 0.0
        for slope, ticks in edges:
            covered += ticks
            if covered >= half:
                return slope
        return edges[-1][0]


def _lower_hull(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Lower convex hull of points in x order (equal x: the lower kept), monotone chain."""
    hull: list[tuple[float, float]] = []
    for x, y in points:
        while len(hull) >= 2:
            (x0, y0), (x1, y1) = hull[-2], hull[-1]
            if (x1 - x0) * (y - y0) - (x - x0) * (y1 - y0) > 0:   # hull[-1] below the chord: keep it
                break
            hull.pop()
        hull.append((x, y))
    return hull
