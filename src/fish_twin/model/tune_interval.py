"""κ1*, its stock thickness and f_max with 95 % intervals from the calibrated parameters' covariance.

A user picks a spring from κ1*: how sure the calibrated model is matters. The intervals come
from :func:`fish_twin.model.uncertainty.propagate` (sigma points along the covariance's
principal directions) applied to :func:`fish_twin.model.analysis.tune` (M14/M15, M17–M19) and
:func:`fish_twin.model.analysis.aes_max_frequency` (M20, the AES's f_max of ``max_safe_frequency``) at the
same condition.

Sigma points are a linearisation: they hold while a 1σ step changes each output by less than a
factor e (:data:`DETERMINED_LN_SIGMA`). A plain fit (λ = 0) of parameters the data do not pin
down has 1σ of tens of e-folds (reel ratio 79× its value on the paper's figures), and gave κ1*
in 3e-55…6e55 N m. Such a result says ``determined: false`` with the parameters to blame, and
its stock range is kept to the thicknesses inside the κ1 bounds (M17–M19): no spring outside
them is a candidate anyway.
"""

from __future__ import annotations

import math
from typing import Any

from fish_twin.model.analysis import Objective, aes_max_frequency, tune
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.stiffness import aes_stiffness, aes_thickness
from fish_twin.model.uncertainty import ParameterUncertainty, propagate

__all__ = ["DETERMINED_LN_SIGMA", "tune_intervals"]

DETERMINED_LN_SIGMA = 1.0
"""Largest 1σ of an output in ln units (a factor e) for which its interval counts as determined."""


def _undetermined(u: ParameterUncertainty) -> list[str]:
    """The log-scaled parameters whose own 1σ exceeds a factor e, widest first."""
    sd = [float(v) ** 0.5 for v in u.matrix().diagonal()]
    wide = sorted(((s, n) for s, n, log in zip(sd, u.parameters, u.log, strict=True)
                   if log and s > DETERMINED_LN_SIGMA), reverse=True)
    return [f"{n} (1σ a factor {math.exp(s):.2g})" for s, n in wide]


def tune_intervals(params: FishParams, frequency_hz: float, pes_stiffness: float, *,
                   objective: Objective = Objective.VARIANCE, convention: ModelConvention | None = None,
                   max_frequency: bool = True) -> dict[str, Any]:
    """95 % intervals of κ1* [N m], the optimal thickness [mm] and f_max [Hz] (AES at κ1*, M20).

    Also the stock thicknesses [mm] the interval of the optimal thickness spans (the springs a
    user would try). Raises :class:`~fish_twin.model.errors.ParameterError` if ``params`` has no
    ``uncertainty`` section.
    """
    def outputs(p: FishParams) -> dict[str, float]:
        r = tune(p, frequency_hz, pes_stiffness, objective=objective, convention=convention)
        out = {"aes_stiffness_optimal": r.aes_stiffness_optimal,
               "aes_thickness_optimal_mm": r.aes_thickness_optimal * 1e3}
        if max_frequency:
            out["max_frequency_hz"] = aes_max_frequency(p, pes_stiffness, convention=convention)
        return out

    intervals = propagate(params, outputs)
    step_mm = params.spine.stock_thickness_step * 1e3
    centre = tune(params, frequency_hz, pes_stiffness, objective=objective, convention=convention)
    # Stock inside the κ1 bounds at the centre (M19): the springs a user could fit at all.
    lo_b = math.ceil(aes_thickness(params, centre.aes_stiffness_min) * 1e3 / step_mm - 1e-9) * step_mm
    hi_b = max(math.floor(aes_thickness(params, centre.aes_stiffness_max) * 1e3 / step_mm + 1e-9) * step_mm, lo_b)
    d = intervals["aes_thickness_optimal_mm"]
    lo = round(min(max(math.floor(d.low / step_mm + 0.5) * step_mm, lo_b, step_mm), hi_b), 6)
    hi = round(min(max(math.floor(d.high / step_mm + 0.5) * step_mm, lo_b, step_mm), hi_b), 6)
    u = params.uncertainty
    assert u is not None
    widest = max((iv.sigma / iv.value for iv in intervals.values() if iv.log_scale and iv.value > 0), default=0.0)
    out: dict[str, Any] = {
        **{name: iv.as_dict() for name, iv in intervals.items()},
        "stock_thickness_mm_range": [lo, hi],
        "stock_stiffness_range": [float(aes_stiffness(params, lo * 1e-3)), float(aes_stiffness(params, hi * 1e-3))],
        "determined": widest <= DETERMINED_LN_SIGMA,
        "basis": (f"the parameter file's posterior covariance of {len(u.parameters)} calibrated parameters "
                  f"({next(iter(intervals.values())).evaluations} model evaluations, sigma points)"),
    }
    if not out["determined"]:
        blame = _undetermined(u)
        out["warning"] = (f"not determined: an output's 1σ is a factor {math.exp(widest):.3g} (the limit of sigma "
                          f"points is a factor e); the file's covariance is wide in "
                          f"{', '.join(blame) if blame else 'a combination of its parameters'}. "
                          "Calibrate with a prior chosen by --cv, or fit --directions, for a usable interval; "
                          "the stock range is kept inside the κ1 bounds")
    return out
