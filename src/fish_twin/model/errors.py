"""Exceptions of the physics layer: each names what was wrong and with which value."""

from __future__ import annotations

__all__ = ["CalibrationError", "FishTwinError", "ParameterError", "SteadyStateError", "TargetError"]


class FishTwinError(Exception):
    """Base class of every error the model raises on purpose."""


class ParameterError(FishTwinError, ValueError):
    """A parameter file or value is missing, unknown, mistyped or out of range."""


class SteadyStateError(FishTwinError, RuntimeError):
    """The periodic steady state could not be found to the requested tolerance."""


class TargetError(FishTwinError, ValueError):
    """A calibration targets file is malformed: unknown metric, missing condition, bad value."""


class CalibrationError(FishTwinError, ValueError):
    """A calibration request is invalid: unknown free parameter, inverted or bad bounds."""
