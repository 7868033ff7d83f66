"""A mission: tail-beat frequencies [Hz] and their time weights, and the error of a bad one.

Light on purpose (no scipy, no steady-state solver): the reel commander's profile checks raise
:class:`MissionError` at node start; :mod:`fish_twin.model.design` re-exports both names.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from fish_twin.model.errors import FishTwinError

__all__ = ["Mission", "MissionError"]


class MissionError(FishTwinError, ValueError):
    """A mission or design request that cannot be met or makes no sense (the message says why)."""


@dataclass(frozen=True)
class Mission:
    """Tail-beat frequencies [Hz] and their time weights (normalised to sum 1)."""

    frequencies_hz: tuple[float, ...]
    weights: tuple[float, ...]

    @classmethod
    def of(cls, frequencies_hz: Sequence[float], weights: Sequence[float]) -> Mission:
        """A validated mission; raises :class:`MissionError` with the reason."""
        f = [float(x) for x in frequencies_hz]
        w = [float(x) for x in weights]
        if not f or len(f) != len(w):
            raise MissionError(f"a mission needs as many weights as frequencies (got {len(f)} and {len(w)})")
        if any(not math.isfinite(x) or x <= 0 for x in f):
            raise MissionError(f"mission frequencies must be finite and > 0 Hz, got {f}")
        if any(not math.isfinite(x) or x < 0 for x in w) or not sum(w) > 0:
            raise MissionError(f"mission weights must be finite, >= 0 and sum to a positive number, got {w}")
        total = sum(w)
        return cls(tuple(f), tuple(x / total for x in w))
