"""Errors of the bag tools."""

from __future__ import annotations

from fish_twin.model.errors import FishTwinError

__all__ = ["BagError"]


class BagError(FishTwinError):
    """A bag that cannot be written, read, recovered or analysed; the message says why."""
