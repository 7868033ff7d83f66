"""Parameter uncertainty of a calibrated fish, and its propagation to what users act on.

A calibrated parameter file may carry an ``uncertainty:`` section: the posterior covariance of
its fitted parameters in the fitting scale g (ln x for log-scaled parameters, x otherwise),
as written by ``fish-twin calibrate``::

    uncertainty:
      parameters: [transmission.reel_ratio, fin_link.mass]
      log: [true, true]
      covariance: [[0.0012, -0.0003], [-0.0003, 0.04]]

:func:`propagate` turns it into an interval of any scalar output y(params) (κ1* [N m], a stock
thickness [m], f_max [Hz]) by deterministic sigma points: along each principal direction v_k
of the covariance (eigenvalue λ_k, together ≥ 99.9 % of its trace), y is evaluated at
g ± √λ_k v_k, and σ_y² = Σ_k ((y₊ − y₋)/2)². Positive outputs are propagated in ln y (the
interval is then asymmetric, never below 0). Cost: 2 evaluations per direction kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fish_twin.model.errors import ParameterError, SteadyStateError

if TYPE_CHECKING:
    from fish_twin.model.params import FishParams

__all__ = ["Interval", "ParameterUncertainty", "propagate", "uncertainty_from_mapping"]

_TRACE_KEPT = 0.999
_Z95 = 1.959963984540054


@dataclass(frozen=True)
class ParameterUncertainty:
    """Posterior covariance of named parameters in their fitting scale (ln x or x)."""

    parameters: tuple[str, ...]
    log: tuple[bool, ...]
    covariance: tuple[tuple[float, ...], ...]

    def matrix(self) -> np.ndarray:
        """The covariance as an n×n array."""
        return np.array(self.covariance, dtype=float)

    def to_mapping(self) -> dict[str, Any]:
        """The ``uncertainty:`` section as plain data."""
        return {"parameters": list(self.parameters), "log": list(self.log),
                "covariance": [list(row) for row in self.covariance]}


def uncertainty_from_mapping(raw: Any, source: str) -> ParameterUncertainty:
    """Validate an ``uncertainty:`` section; raises :class:`ParameterError` saying what is wrong."""
    where = f"{source}: uncertainty"
    if not isinstance(raw, Mapping) or set(map(str, raw)) != {"parameters", "log", "covariance"}:
        raise ParameterError(f"{where}: must be a mapping with exactly parameters, log, covariance")
    names, logs, cov = raw["parameters"], raw["log"], raw["covariance"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and "." in n for n in names):
        raise ParameterError(f"{where}.parameters: a non-empty list of section.key names")
    if len(set(names)) != len(names):
        raise ParameterError(f"{where}.parameters: a name appears twice")
    if not isinstance(logs, list) or len(logs) != len(names) or not all(isinstance(b, bool) for b in logs):
        raise ParameterError(f"{where}.log: one true/false per parameter")
    n = len(names)
    if not isinstance(cov, list) or len(cov) != n or not all(isinstance(r, list) and len(r) == n for r in cov):
        raise ParameterError(f"{where}.covariance: a {n}×{n} list of lists")
    try:
        m = np.array(cov, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}.covariance: entries must be numbers") from None
    if not np.all(np.isfinite(m)):
        raise ParameterError(f"{where}.covariance: entries must be finite")
    if not np.allclose(m, m.T, rtol=1e-9, atol=1e-300):
        raise ParameterError(f"{where}.covariance: not symmetric")
    eig = np.linalg.eigvalsh(m)
    if eig.min() < -1e-9 * max(float(eig.max()), 1e-300):
        raise ParameterError(f"{where}.covariance: not positive semi-definite (eigenvalue {eig.min():.3g})")
    return ParameterUncertainty(tuple(names), tuple(logs), tuple(tuple(float(v) for v in r) for r in m))


@dataclass(frozen=True)
class Interval:
    """An output's value, 1σ and central 95 % interval (same unit as the output)."""

    value: float
    sigma: float
    low: float
    high: float
    evaluations: int
    log_scale: bool

    def as_dict(self) -> dict[str, float]:
        """value, sigma, low_95, high_95."""
        return {"value": self.value, "sigma": self.sigma, "low_95": self.low, "high_95": self.high}


def _directions(cov: np.ndarray) -> list[np.ndarray]:
    lam, vec = np.linalg.eigh(cov)
    order = np.argsort(lam)[::-1]
    lam, vec = np.clip(lam[order], 0.0, None), vec[:, order]
    total = float(lam.sum())
    if total <= 0:
        return []
    out, acc = [], 0.0
    for k in range(lam.size):
        out.append(math.sqrt(lam[k]) * vec[:, k])
        acc += float(lam[k])
        if acc >= _TRACE_KEPT * total:
            break
    return out


def _shifted(params: FishParams, u: ParameterUncertainty, delta: np.ndarray) -> FishParams:
    from fish_twin.model.params import params_to_mapping

    data = params_to_mapping(params)
    changes = {}
    for name, log, d in zip(u.parameters, u.log, delta, strict=True):
        section, _, key = name.partition(".")
        x = float(data[section][key])
        changes[name] = x * math.exp(d) if log else x + d
    return params.replace(**changes)


def propagate(params: FishParams, outputs: Callable[[FishParams], Mapping[str, float]],
              uncertainty: ParameterUncertainty | None = None) -> dict[str, Interval]:
    """Value, 1σ and 95 % interval of each of ``outputs(params)`` from the parameters' covariance.

    ``uncertainty`` defaults to the file's (``params.uncertainty``); raises
    :class:`ParameterError` when there is none. Outputs > 0 at the centre are propagated in ln y.
    """
    u = uncertainty if uncertainty is not None else params.uncertainty
    if u is None:
        raise ParameterError(f"{params.source}: no uncertainty section (calibrate the parameters to get one)")
    y0 = {k: float(v) for k, v in outputs(params).items()}
    sq = dict.fromkeys(y0, 0.0)
    evaluations = 1
    for d in _directions(u.matrix()):
        sides: list[tuple[dict[str, float], float]] = []
        for sign in (1.0, -1.0):
            # A step out of a parameter's valid range, or to a fish with no steady state: shorter.
            for shrink in (1.0, 0.5, 0.25):
                try:
                    y = {k: float(v) for k, v in outputs(_shifted(params, u, sign * shrink * d)).items()}
                except (ParameterError, SteadyStateError):
                    continue
                evaluations += 1
                sides.append((y, shrink))
                break
            else:
                sides.append((y0, 1.0))
        (yp, sp), (ym, sm) = sides
        for k, c in y0.items():
            if c > 0 and yp[k] > 0 and ym[k] > 0:
                slope = (math.log(yp[k] / c) / sp - math.log(ym[k] / c) / sm) / 2.0
            else:
                slope = ((yp[k] - c) / sp - (ym[k] - c) / sm) / 2.0
            sq[k] += slope * slope
    out = {}
    for k, c in y0.items():
        s = math.sqrt(sq[k])
        if c > 0:
            out[k] = Interval(c, c * s, c * math.exp(-_Z95 * s), c * math.exp(_Z95 * s), evaluations, True)
        else:
            out[k] = Interval(c, s, c - _Z95 * s, c + _Z95 * s, evaluations, False)
    return out


def names_known(params_mapping: Mapping[str, Any], u: ParameterUncertainty, source: str) -> None:
    """Every parameter of ``u`` is a float of the parameter file; raises :class:`ParameterError`."""
    for name in u.parameters:
        section, _, key = name.partition(".")
        sec = params_mapping.get(section)
        if not isinstance(sec, Mapping) or key not in sec or isinstance(sec[key], (bool, str)):
            raise ParameterError(f"{source}: uncertainty: {name!r} is not a parameter of the file")
