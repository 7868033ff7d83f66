"""Spine stiffness from its strip's geometry and back: κ = E w d³ / (12 l) (MODEL.md §1).

numpy only, so that a node needing the thickness of a κ1 (motor_power) does not import scipy
and the steady-state solver (:mod:`fish_twin.model.stiffness` re-exports these).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fish_twin.model.params import FishParams

__all__ = ["aes_stiffness", "aes_thickness", "pes_stiffness", "pes_thickness", "spine_stiffness", "spine_thickness"]


def spine_stiffness(youngs_modulus: float, width: float, thickness: Any, length: float) -> Any:
    """κ = E w d³ / (12 l) [N m] of a rectangular spring-steel strip (MODEL.md §1).

    ``thickness`` d [m] may be an array.
    """
    d = np.asarray(thickness, dtype=float)
    if np.any(~np.isfinite(d)) or np.any(d <= 0.0):
        raise ValueError(f"thickness must be finite and > 0 m, got {thickness}")
    k = youngs_modulus * width * d**3 / (12.0 * length)
    return float(k) if k.ndim == 0 else k


def spine_thickness(youngs_modulus: float, width: float, stiffness: Any, length: float) -> Any:
    """d = (12 l κ / (E w))^(1/3) [m], the inverse of :func:`spine_stiffness`."""
    k = np.asarray(stiffness, dtype=float)
    if np.any(~np.isfinite(k)) or np.any(k < 0.0):
        raise ValueError(f"stiffness must be finite and >= 0 N m, got {stiffness}")
    d = np.cbrt(12.0 * length * k / (youngs_modulus * width))
    return float(d) if d.ndim == 0 else d


def aes_stiffness(params: FishParams, thickness: Any) -> Any:
    """κ1 [N m] of an AES of thickness d_T1 [m]."""
    s = params.spine
    return spine_stiffness(s.youngs_modulus, s.aes_width, thickness, s.aes_length)


def aes_thickness(params: FishParams, stiffness: Any) -> Any:
    """d_T1 [m] of an AES of stiffness κ1 [N m]."""
    s = params.spine
    return spine_thickness(s.youngs_modulus, s.aes_width, stiffness, s.aes_length)


def pes_stiffness(params: FishParams, thickness: Any) -> Any:
    """κ2 [N m] of a PES of thickness d_T2 [m]."""
    s = params.spine
    return spine_stiffness(s.youngs_modulus, s.pes_width, thickness, s.pes_length)


def pes_thickness(params: FishParams, stiffness: Any) -> Any:
    """d_T2 [m] of a PES of stiffness κ2 [N m]."""
    s = params.spine
    return spine_thickness(s.youngs_modulus, s.pes_width, stiffness, s.pes_length)
