"""Node parameters declared from one spec: default, unit, range or choices, read-only.

A spec gives the rclpy descriptor (range, unit in the description) and the reason a new value
is refused; :class:`~fish_twin.nodes.twin_node.TwinNode` refuses it with that reason and keeps
the old value.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

__all__ = ["ParamSpec"]


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: default, unit, range or choices, and whether it may change at runtime."""

    name: str
    default: Any
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False
    validate: Callable[[Any], str | None] | None = None
    """A further check of a value: the reason it is refused, or None."""

    def descriptor(self) -> ParameterDescriptor:
        """The rclpy descriptor: type, range, read-only, unit and choices in the description."""
        unit = f" [{self.unit}]" if self.unit else ""
        extra = f" (one of: {', '.join(self.choices)})" if self.choices else ""
        d = ParameterDescriptor(name=self.name, description=f"{self.description}{unit}{extra}",
                                read_only=self.read_only)
        if isinstance(self.default, bool):
            d.type = ParameterType.PARAMETER_BOOL
        elif isinstance(self.default, int):
            d.type = ParameterType.PARAMETER_INTEGER
            if self.low is not None and self.high is not None:
                d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
        elif isinstance(self.default, float):
            d.type = ParameterType.PARAMETER_DOUBLE
            if self.low is not None and self.high is not None:
                d.floating_point_range = [FloatingPointRange(from_value=float(self.low),
                                                             to_value=float(self.high), step=0.0)]
        elif isinstance(self.default, str):
            d.type = ParameterType.PARAMETER_STRING
        return d

    def check(self, value: Any) -> str | None:
        """The reason ``value`` is refused, or None."""
        if isinstance(self.default, bool):
            return None if isinstance(value, bool) else f"{self.name} must be a bool"
        if isinstance(self.default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{self.name} must be a number{self._unit()}"
            if isinstance(self.default, int) and not isinstance(value, int):
                return f"{self.name} must be an integer"
            if not math.isfinite(value):
                return f"{self.name} = {value}: must be finite"
            if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
                return f"{self.name} = {value}: outside [{self.low:g}, {self.high:g}]{self._unit()}"
            return None
        if isinstance(self.default, str) and self.choices and value not in self.choices:
            return f"{self.name} = {value!r}: must be one of {', '.join(self.choices)}"
        if isinstance(self.default, str) and not isinstance(value, str):
            return f"{self.name} must be a string"
        return self.validate(value) if self.validate is not None else None

    def _unit(self) -> str:
        return f" {self.unit}" if self.unit else ""
