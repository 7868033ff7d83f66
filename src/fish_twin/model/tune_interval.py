"""κ1*, its stock thickness and f_max with 95 % intervals from the calibrated parameters' covariance.

A user picks a spring from κ1*: how sure the calibrated model is matters. The intervals come
from :func:`fish_twin.model.uncertainty.propagate` (sigma points along the covariance's
principal directions) applied to :func:`fish_twin.model.analysis.tune` (M14/M15, M17–M19) and
:func:`fish_twin.model.analysis.max_safe_frequency` (M20) at the same condition.
"""

from __future__ import annotations

import math
from typing import Any

from fish_twin.model.analysis import Objective, max_safe_frequency, tune
from fish_twin.model.params import FishParams, ModelConvention
from fish_twin.model.stiffness import aes_stiffness
from fish_twin.model.uncertainty import propagate

__all__ = ["tune_intervals"]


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
            out["max_frequency_hz"] = max_safe_frequency(p, pes_stiffness, convention=convention).aes_frequency_hz
        return out

    intervals = propagate(params, outputs)
    step_mm = params.spine.stock_thickness_step * 1e3
    d = intervals["aes_thickness_optimal_mm"]
    lo = max(round(math.floor(d.low / step_mm + 0.5) * step_mm, 6), step_mm)
    hi = max(round(math.floor(d.high / step_mm + 0.5) * step_mm, 6), step_mm)
    u = params.uncertainty
    assert u is not None
    return {
        **{name: iv.as_dict() for name, iv in intervals.items()},
        "stock_thickness_mm_range": [lo, hi],
        "stock_stiffness_range": [float(aes_stiffness(params, lo * 1e-3)), float(aes_stiffness(params, hi * 1e-3))],
        "basis": (f"the parameter file's posterior covariance of {len(u.parameters)} calibrated parameters "
                  f"({next(iter(intervals.values())).evaluations} model evaluations, sigma points)"),
    }
