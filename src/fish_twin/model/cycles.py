"""Statistics over one whole periodic cycle of the steady state (MODEL.md §3, last bullet)."""

from __future__ import annotations

import numpy as np

__all__ = ["cycle_peak"]


def cycle_peak(x: np.ndarray) -> np.ndarray:
    """Maximum over one whole periodic cycle (last axis), refined between samples.

    A parabola through the largest sample and its two (periodic) neighbours puts the peak
    between samples, so peaks converge as O(h⁴) rather than O(h²) with the step: metrics
    then agree across grids (maps vs single runs) to ~1e-8 instead of ~1e-4.
    """
    y = np.asarray(x, dtype=float)
    i = np.argmax(y, axis=-1)[..., None]
    n = y.shape[-1]
    y0 = np.take_along_axis(y, (i - 1) % n, axis=-1)[..., 0]
    y1 = np.take_along_axis(y, i, axis=-1)[..., 0]
    y2 = np.take_along_axis(y, (i + 1) % n, axis=-1)[..., 0]
    curvature = y0 - 2.0 * y1 + y2
    safe = np.where(curvature < 0.0, curvature, -1.0)
    return np.asarray(np.where(curvature < 0.0, y1 - (y0 - y2) ** 2 / (8.0 * safe), y1))
