"""Elementwise functions that keep Python floats as floats.

The model's functions serve two callers: the live nodes, one instant at a time with Python
floats, and the batch integrator with numpy arrays. numpy ufuncs on a float cost ~1 µs and
return numpy scalars, whose arithmetic is slow; ``math`` on floats is ~10× faster. These
dispatch on the argument's type, so one formula serves both paths.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["arcsin", "cos", "signed_square", "sin", "sqrt"]


def cos(x: Any) -> Any:
    """cos of a float (math) or an array (numpy)."""
    return math.cos(x) if type(x) is float else np.cos(x)


def sin(x: Any) -> Any:
    """sin of a float (math) or an array (numpy)."""
    return math.sin(x) if type(x) is float else np.sin(x)


def sqrt(x: Any) -> Any:
    """Square root of a float (math) or an array (numpy)."""
    return math.sqrt(x) if type(x) is float else np.sqrt(x)


def arcsin(x: Any) -> Any:
    """asin of a float (math) or an array (numpy)."""
    return math.asin(x) if type(x) is float else np.arcsin(x)


def signed_square(x: Any) -> Any:
    """x |x|, the shape of quadratic drag (M6)."""
    return x * abs(x)
