"""Free parameters of a calibration: dotted names of the parameter file, bounds, scale.

``section.key=LO:HI[:log]``: the optimiser works on u ∈ [0, 1] per parameter, x = lo + u (hi − lo)
or lo (hi/lo)^u (log scale, for positive quantities).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fish_twin.model.errors import CalibrationError, FishTwinError
from fish_twin.model.params import FishParams, params_to_mapping

__all__ = ["FreeParameter", "current_value", "parse_free"]


@dataclass(frozen=True)
class FreeParameter:
    """A fitted parameter: dotted name, bounds in its unit, log scale or linear."""

    name: str
    lower: float
    upper: float
    log: bool = False

    def value(self, u: Any) -> Any:
        """Physical value at the optimiser's coordinate u ∈ [0, 1]."""
        if self.log:
            return self.lower * (self.upper / self.lower) ** np.asarray(u)
        return self.lower + np.asarray(u) * (self.upper - self.lower)

    def coordinate(self, x: float) -> float:
        """u ∈ [0, 1] of the physical value ``x`` (clipped into the bounds)."""
        x = min(max(x, self.lower), self.upper)
        if self.log:
            return math.log(x / self.lower) / math.log(self.upper / self.lower)
        return (x - self.lower) / (self.upper - self.lower)

    def derivative(self, u: float) -> float:
        """dx/du at u."""
        return float(self.value(u)) * math.log(self.upper / self.lower) if self.log else self.upper - self.lower

    def scale_derivative(self) -> float:
        """dg/du of the fitting scale g (ln x for log, x for linear): ln(hi/lo) or hi − lo, constant."""
        return math.log(self.upper / self.lower) if self.log else self.upper - self.lower

    def spec(self) -> str:
        """The free parameter as written on the command line (``path[:low:high]``)."""
        return f"{self.name}={self.lower:g}:{self.upper:g}{':log' if self.log else ''}"


def current_value(params: FishParams, name: str) -> float:
    """The value of ``section.key`` in ``params``; raises :class:`CalibrationError` if not a float."""
    data = params_to_mapping(params)
    section, _, key = name.partition(".")
    if section not in data or section == "provenance" or key not in data[section]:
        raise CalibrationError(f"free parameter {name!r}: unknown parameter (use section.key of the parameter file)")
    value = data[section][key]
    if isinstance(value, bool) or not isinstance(value, float):
        raise CalibrationError(f"free parameter {name!r}: not a continuous parameter ({value!r})")
    return float(value)


def parse_free(specs: Sequence[str], params: FishParams) -> list[FreeParameter]:
    """Parse ``section.key=LO:HI[:log]`` specs; raises :class:`CalibrationError` with the reason."""
    out: list[FreeParameter] = []
    for spec in specs:
        name, sep, bounds = spec.partition("=")
        name = name.strip()
        if not sep:
            raise CalibrationError(f"free parameter {spec!r}: expected section.key=LO:HI[:log]")
        current_value(params, name)
        parts = [p.strip() for p in bounds.split(":")]
        log = len(parts) == 3 and parts[2] == "log"
        if len(parts) not in (2, 3) or (len(parts) == 3 and not log):
            raise CalibrationError(f"free parameter {spec!r}: bounds must be LO:HI or LO:HI:log")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise CalibrationError(
                f"free parameter {spec!r}: bounds {parts[0]!r}, {parts[1]!r} are not numbers") from None
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise CalibrationError(f"free parameter {spec!r}: bounds must be finite")
        if not lo < hi:
            raise CalibrationError(f"free parameter {spec!r}: inverted or empty bounds (lower {lo:g} >= upper {hi:g})")
        if log and lo <= 0:
            raise CalibrationError(f"free parameter {spec!r}: a log scale needs a lower bound > 0")
        if any(p.name == name for p in out):
            raise CalibrationError(f"free parameter {name!r} given twice")
        try:
            params.replace(**{name: lo})
            params.replace(**{name: hi})
        except FishTwinError as exc:
            raise CalibrationError(f"free parameter {spec!r}: a bound is not a valid value: {exc}") from None
        out.append(FreeParameter(name, lo, hi, log))
    if not out:
        raise CalibrationError("no free parameters given")
    return out
