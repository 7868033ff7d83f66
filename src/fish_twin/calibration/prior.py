"""Priors on free parameters: what we believed before the data, as extra residuals (MAP fitting).

Each free parameter gets a Gaussian prior in its fitting scale: log-normal for a log-scaled
(positive) parameter, normal for a linear one. Its residual is

    r_p = √λ · (g(x) − g(c)) / w,   g = ln for log parameters, identity otherwise,

with centre ``c`` (default: the start value), width ``w`` (ln units for log parameters, e.g.
0.7 ≈ a factor 2 at 1σ; the parameter's unit otherwise) and the global strength λ ≥ 0 chosen
by cross-validation (:mod:`cv`). λ = 0 is the unregularised least-squares fit. Appended to the
data residuals, ½Σr² is then the negative log posterior: the fit is the MAP estimate.
λ = ∞ (``inf``) keeps every parameter at its centre: no fit, the start as it is. Cross-validation
compares it like any other strength, so a calibration that does not predict better than its
start is not chosen.

A prior file section (``prior:`` in ``config/calibrate_*.yaml``)::

    prior:
      width: 0.7                      # default width for every free parameter
      widths: {transmission.eccentric_ratio: 0.15}
      centres: {fin_link.mass: 0.02}  # default: the start value
      strengths: [0, 0.03, 0.3, 3]    # the grid cross-validation chooses λ from
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fish_twin.calibration.free import FreeParameter
from fish_twin.model.errors import CalibrationError

__all__ = ["DEFAULT_STRENGTHS", "DEFAULT_WIDTH", "Prior", "parse_prior", "parse_strengths"]

DEFAULT_WIDTH = 0.7
"""Default prior width: ln units for log parameters (1σ ≈ a factor 2), the unit otherwise."""
DEFAULT_STRENGTHS = (0.0, 0.03, 0.3, 3.0)
"""Prior strengths λ tried by cross-validation when none are given."""


@dataclass(frozen=True)
class Prior:
    """Centres [parameter units] and widths [ln units or parameter units] of the free parameters."""

    free: tuple[FreeParameter, ...]
    centres: tuple[float, ...]
    widths: tuple[float, ...]
    strength: float = 1.0

    def with_strength(self, strength: float) -> Prior:
        """The same prior with global strength λ ≥ 0."""
        if math.isnan(strength) or strength < 0:
            raise CalibrationError(f"prior strength {strength!r}: must be a number >= 0 (or inf)")
        return Prior(self.free, self.centres, self.widths, float(strength))

    @property
    def keeps_start(self) -> bool:
        """λ = ∞: every parameter stays at its centre (no fit)."""
        return math.isinf(self.strength)

    def _scale(self, x: np.ndarray) -> np.ndarray:
        return np.array([math.log(v) if p.log else v for p, v in zip(self.free, x, strict=True)])

    def residuals(self, u: np.ndarray) -> np.ndarray:
        """√λ (g(x(u)) − g(c)) / w per free parameter (u: the optimiser's coordinates in [0, 1])."""
        if self.strength == 0.0:
            return np.zeros(0)
        x = np.array([float(p.value(ui)) for p, ui in zip(self.free, u, strict=True)])
        r = math.sqrt(self.strength) * (self._scale(x) - self._scale(np.array(self.centres)))
        return np.asarray(r / np.array(self.widths), dtype=float)

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        """∂r_p/∂u: diagonal, dg/du = ln(hi/lo) (log) or hi − lo (linear), times √λ / w."""
        if self.strength == 0.0:
            return np.zeros((0, len(self.free)))
        d = np.array([math.log(p.upper / p.lower) if p.log else p.upper - p.lower for p in self.free])
        return np.diag(math.sqrt(self.strength) * d / np.array(self.widths))

    def precision_scaled(self) -> np.ndarray:
        """The prior's precision in the fitting scale g (ln x or x): λ / w² on the diagonal."""
        return np.diag(self.strength / np.array(self.widths) ** 2)

    def describe(self) -> str:
        """One line per parameter: centre and width, as written in provenance."""
        return ", ".join(f"{p.name}~{'lognormal' if p.log else 'normal'}({c:.6g}, {w:g})"
                         for p, c, w in zip(self.free, self.centres, self.widths, strict=True))


def _positive(where: str, raw: Any) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw) or not raw > 0:
        raise CalibrationError(f"{where} = {raw!r}: a prior width must be a finite number > 0")
    return float(raw)


def parse_prior(raw: Any, free: Sequence[FreeParameter], starts: Sequence[float], *,
                source: str = "prior") -> Prior:
    """Validate a ``prior:`` mapping against the free parameters; centres default to ``starts``.

    Raises :class:`CalibrationError` for an unknown key or parameter, a width ≤ 0 or a centre
    outside the parameter's bounds.
    """
    raw = {} if raw is None else raw
    if not isinstance(raw, Mapping):
        raise CalibrationError(f"{source}: must be a mapping (width, widths, centres, strengths)")
    unknown = sorted(set(map(str, raw)) - {"width", "widths", "centres", "strengths"})
    if unknown:
        raise CalibrationError(f"{source}: unknown key(s) {', '.join(unknown)} (known: width, widths, centres, "
                               "strengths)")
    default = _positive(f"{source}.width", raw.get("width", DEFAULT_WIDTH))
    names = [p.name for p in free]
    per: dict[str, dict[str, Any]] = {}
    for key in ("widths", "centres"):
        section = raw.get(key) or {}
        if not isinstance(section, Mapping):
            raise CalibrationError(f"{source}.{key}: must be a mapping parameter -> value")
        for name in section:
            if name not in names:
                raise CalibrationError(f"{source}.{key}: {name!r} is not a free parameter (free: {', '.join(names)})")
        per[key] = dict(section)
    widths = tuple(_positive(f"{source}.widths.{p.name}", per["widths"].get(p.name, default)) for p in free)
    centres: list[float] = []
    for p, start in zip(free, starts, strict=True):
        c = per["centres"].get(p.name, start)
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c):
            raise CalibrationError(f"{source}.centres.{p.name} = {c!r}: must be a finite number")
        if not p.lower <= c <= p.upper:
            what = "centre" if p.name in per["centres"] else "centre (the start value)"
            raise CalibrationError(f"{source}: {p.name}: prior {what} {c:g} is outside the bounds "
                                   f"[{p.lower:g}, {p.upper:g}]")
        centres.append(float(c))
    return Prior(tuple(free), tuple(centres), widths)


def parse_strengths(raw: Any, *, source: str = "prior strengths") -> tuple[float, ...]:
    """A non-empty list of strengths λ ≥ 0 or inf (a comma list on the command line, or YAML)."""
    if isinstance(raw, str):
        parts: list[Any] = [s.strip() for s in raw.split(",") if s.strip()]
        try:
            values = [float(s) for s in parts]
        except ValueError:
            raise CalibrationError(f"{source} {raw!r}: expected numbers >= 0 (or inf) separated by commas") from None
    elif isinstance(raw, (list, tuple)):
        values = list(raw)
    else:
        raise CalibrationError(f"{source} {raw!r}: expected a list of numbers >= 0")
    if not values:
        raise CalibrationError(f"{source}: empty")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or v < 0:
            raise CalibrationError(f"{source}: {v!r} is not a number >= 0 (or inf)")
    return tuple(sorted({float(v) for v in values}))
