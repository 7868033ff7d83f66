"""Fitting only the directions the data pin down: a truncated SVD of the whitened Jacobian.

A prior (:mod:`prior`) shrinks every direction of parameter space a little; this keeps the
poorly seen directions exactly where they start and fits the well seen ones freely. In the
fitting scale g (ln x for log-scaled parameters, x otherwise) whitened by the prior widths w
(``DEFAULT_WIDTH`` per parameter without a prior), the data residuals' Jacobian at the start is

    J_w = ∂r/∂g · diag(w) = U S Vᵀ,

and the fit moves only along its K leading right-singular vectors v_1 … v_K:

    g = g_0 + diag(w) V_K z,   z ∈ R^K (in prior widths).

The other n − K directions stay at the start (the prior's centre when it is centred there).
A parameter's *data share* is its weight in the fitted subspace, Σ_{j ≤ K} V_ij² ∈ [0, 1]: below
½ it is reported *kept at its prior*. The directions are computed once, from the training
residuals at the start (in cross-validation: from each fold's own training items, so nothing
held out leaks in). K is chosen by cross-validation (``--directions``, :mod:`cv`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fish_twin.calibration.free import FreeParameter
from fish_twin.model.errors import CalibrationError

__all__ = ["Subspace", "parse_directions"]


@dataclass(frozen=True)
class Subspace:
    """The K fitted directions at ``u0``: u(z) = clip(u0 + basis z, 0, 1)."""

    u0: np.ndarray
    basis: np.ndarray
    """(n, K): ∂u/∂z, one column per fitted direction (z in prior widths)."""
    vectors: np.ndarray
    """(K, n): the whitened right-singular vectors (unit length)."""
    singular_values: np.ndarray
    """Every singular value of J_w, largest first."""
    widths: np.ndarray
    """(n,): the whitening widths w in the fitting scale."""

    @classmethod
    def at_start(cls, jac_u: np.ndarray, free: Sequence[FreeParameter], widths: Sequence[float],
                 u0: np.ndarray, rank: int) -> Subspace:
        """The ``rank`` leading directions of the fitted residuals' Jacobian ``jac_u`` (∂r/∂u at u0)."""
        n = len(free)
        if not 1 <= rank <= n:
            raise CalibrationError(f"--directions {rank}: must be between 1 and the {n} free parameters")
        dg_du = np.array([p.scale_derivative() for p in free])
        w = np.asarray(widths, dtype=float)
        jac_w = jac_u / dg_du[None, :] * w[None, :]
        _, sv, vt = np.linalg.svd(jac_w, full_matrices=True)
        vectors = vt[:rank]
        basis = (w / dg_du)[:, None] * vectors.T
        return cls(u0=np.asarray(u0, dtype=float).copy(), basis=basis, vectors=vectors,
                   singular_values=np.asarray(sv, dtype=float), widths=w)

    @property
    def rank(self) -> int:
        """K, the number of fitted directions."""
        return int(self.vectors.shape[0])

    def u(self, z: np.ndarray) -> np.ndarray:
        """The optimiser's coordinates u ∈ [0, 1]ⁿ at subspace coordinates z."""
        return np.asarray(np.clip(self.u0 + self.basis @ z, 0.0, 1.0))

    def shares(self) -> np.ndarray:
        """Each parameter's weight in the fitted subspace, Σ_j V_ij² ∈ [0, 1]."""
        return np.asarray(np.clip(np.sum(self.vectors ** 2, axis=0), 0.0, 1.0))

    def describe(self, free: Sequence[FreeParameter], top: int = 3) -> list[str]:
        """One line per direction: its singular value and its largest whitened components."""
        out = []
        for j, v in enumerate(self.vectors):
            order = np.argsort(-np.abs(v))[:top]
            parts = " ".join(f"{v[i]:+.2f} {('ln ' if free[i].log else '') + free[i].name}" for i in order)
            out.append(f"direction {j + 1} (singular value {self.singular_values[j] / self.singular_values[0]:.2g} "
                       f"of the largest): {parts}")
        return out


def parse_directions(raw: Any, n: int, *, source: str = "--directions") -> tuple[int | None, ...]:
    """Direction counts K to compare: integers 1 … n or ``all`` (None: every direction, the plain fit).

    A comma list on the command line or a YAML list; K = n is the same as ``all``. Raises
    :class:`CalibrationError` for anything else.
    """
    if isinstance(raw, str):
        parts: list[Any] = [s.strip() for s in raw.split(",") if s.strip()]
    elif isinstance(raw, (list, tuple)):
        parts = list(raw)
    elif isinstance(raw, int) and not isinstance(raw, bool):
        parts = [raw]
    else:
        raise CalibrationError(f"{source} {raw!r}: expected integers 1..{n} or 'all', separated by commas")
    if not parts:
        raise CalibrationError(f"{source}: empty")
    out: set[int | None] = set()
    for part in parts:
        if isinstance(part, str) and part.lower() == "all":
            out.add(None)
            continue
        try:
            if isinstance(part, bool) or (isinstance(part, float) and not part.is_integer()):
                raise ValueError
            k = int(part)
        except (TypeError, ValueError):
            raise CalibrationError(f"{source}: {part!r} is not an integer 1..{n} or 'all'") from None
        if not 1 <= k <= n:
            raise CalibrationError(f"{source}: {k} directions with {n} free parameters: must be 1..{n} (or 'all')")
        out.add(None if k == n else k)
    return tuple(sorted(out, key=lambda k: n if k is None else k))
