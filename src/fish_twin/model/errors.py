"""Exceptions of the physics layer: each names what was wrong and with which value."""

from __future__ import annotations

__all__ = ["FishTwinError", "ParameterError", "SteadyStateError"]


class FishTwinError(Exception):
    """Base class of every error the model raises on purpose."""


class ParameterError(FishTwinError, ValueError):
    """A parameter file or value is missing, unknown, mistyped or out of range."""


class SteadyStateError(FishTwinError, RuntimeError):
    """The periodic steady state could not be found to the requested tolerance."""
