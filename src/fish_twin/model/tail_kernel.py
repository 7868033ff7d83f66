"""The batch RK4 of the free row M7, compiled (numba): the same arithmetic as :func:`tail.rk4_step`.

:func:`fish_twin.model.steady_state` integrates many conditions over the same drive phases.
The numpy path pays ~5 µs per array operation and ~100 operations per step; this kernel runs
the identical formulas (``tail.fin_acceleration``: M6 drag on the strips, M7's moment balance
about O2, the PES damping) as a loop over conditions, compiled once and cached on disk. ``test/model`` checks it
against the numpy path to rounding. Without numba the numpy path is used.
"""

from __future__ import annotations

from typing import Any

import numpy as np

numba: Any
try:
    import numba
except ImportError:                 # pragma: no cover - numba is a dependency; numpy is the fallback
    numba = None

__all__ = ["AVAILABLE", "integrate"]

AVAILABLE = numba is not None


def _fin_acc(q2: float, v2: float, stages: np.ndarray, j: int, w: float, w2: float, k2: float,
             points: np.ndarray, weights: np.ndarray, normal_drag: float, mass_com: float, inertia_o2: float,
             damping: float) -> float:
    """q̈2 [rad/s²]: ``tail.fin_acceleration`` at stage phase j for ω = w (w2 = ω²), the same operations."""
    q1, q1_rate, q1_acc = stages[0, j], stages[1, j] * w, stages[2, j] * w2
    c, s = np.cos(q2), np.sin(q2)
    theta2_rate = q1_rate + v2
    v_n0 = (stages[3, j] * w) * c - (stages[4, j] * w) * s
    a_o2_n = (stages[6, j] * w2) * c - (stages[5, j] * w2) * s
    moment = 0.0
    for p in range(points.shape[0]):
        v_nk = v_n0 + points[p] * theta2_rate
        f_nk = -(normal_drag * weights[p]) * (v_nk * abs(v_nk))
        moment = moment + points[p] * f_nk
    return float((moment - k2 * (q2 - q1) - damping * (theta2_rate - 2.0 * q1_rate) - mass_com * a_o2_n)
                 / inertia_o2 - q1_acc)


if numba is not None:
    _fin_acc = numba.njit(inline="always", cache=True)(_fin_acc)


def _integrate_py(q: np.ndarray, v: np.ndarray, column: np.ndarray, h: np.ndarray, k2: np.ndarray,
                  omega: np.ndarray, stages: np.ndarray, n_steps: int, points: np.ndarray, weights: np.ndarray,
                  normal_drag: float, mass_com: float, inertia_o2: float, damping: float,
                  out_q: np.ndarray, out_v: np.ndarray, record: bool) -> None:
    """Advance every (q, v) by ``n_steps`` RK4 steps in place; condition i uses column[i].

    ``stages`` is (7, 2N): q1, q̇1, q̈1, l1 q̇1, l̇1, a_O2,x, a_O2,y (:class:`tail.FinDrive`) at
    the 2N stage phases of a cycle for ω = 1 rad/s; at constant ω the drive is a function of the
    phase, rates scale with ω and accelerations with ω² (MODEL.md §2). Step k starts at stage
    2k mod 2N (``tail.rk4_step``: the drive at the start, middle and end). With ``record`` the
    state before each step goes to out_q/out_v (n_steps, M).
    """
    m = stages.shape[1]
    for i in range(q.shape[0]):
        b = column[i]
        qi, vi, hh, kk = q[i], v[i], h[b], k2[b]
        w = omega[b]
        w2 = w * w
        for k in range(n_steps):
            if record:
                out_q[k, i] = qi
                out_v[k, i] = vi
            j0 = (2 * k) % m
            j1 = (j0 + 1) % m
            j2 = (j0 + 2) % m
            a1 = _fin_acc(qi, vi, stages, j0, w, w2, kk, points, weights, normal_drag, mass_com, inertia_o2, damping)
            vb = vi + 0.5 * hh * a1
            a2 = _fin_acc(qi + 0.5 * hh * vi, vb, stages, j1, w, w2, kk, points, weights, normal_drag, mass_com,
                          inertia_o2, damping)
            vc = vi + 0.5 * hh * a2
            a3 = _fin_acc(qi + 0.5 * hh * vb, vc, stages, j1, w, w2, kk, points, weights, normal_drag, mass_com,
                          inertia_o2, damping)
            vd = vi + hh * a3
            a4 = _fin_acc(qi + hh * vc, vd, stages, j2, w, w2, kk, points, weights, normal_drag, mass_com,
                          inertia_o2, damping)
            qi, vi = (qi + (hh / 6.0) * (vi + 2.0 * vb + 2.0 * vc + vd),
                      vi + (hh / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4))
        q[i] = qi
        v[i] = vi


_compiled: Any = None


def integrate(q: np.ndarray, v: np.ndarray, column: np.ndarray, h: np.ndarray, k2: np.ndarray,
              omega: np.ndarray, stages: np.ndarray, n_steps: int, points: np.ndarray, weights: np.ndarray,
              normal_drag: float, mass_com: float, inertia_o2: float, record: bool, damping: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The compiled :func:`_integrate_py` on copies of q, v: (q_end, v_end, qs, vs) [rad, rad/s]."""
    global _compiled
    if _compiled is None:
        _compiled = numba.njit(cache=True, nogil=True)(_integrate_py) if numba is not None else _integrate_py
    q, v = np.array(q, dtype=float), np.array(v, dtype=float)
    shape = (n_steps, q.shape[0]) if record else (1, 1)
    out_q, out_v = np.empty(shape), np.empty(shape)
    _compiled(q, v, column, h, k2, omega, stages, n_steps, points, weights, normal_drag, mass_com, inertia_o2,
              float(damping), out_q, out_v, record)
    return q, v, out_q, out_v
