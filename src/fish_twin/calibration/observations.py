"""Measured periodic signals as harmonics of the motor angle, and the model's same harmonics.

A recording of a fish running at a steady frequency (a bag) reduces to Fourier coefficients
of each signal over the motor angle φm: x(φm) ≈ a0 + Σ_h (a_h cos hφm + b_h sin hφm). The
model's periodic steady state at the recording's (f, κ1, κ2) gives the same coefficients
exactly (uniform phase grid, MODEL.md §2–§5), so calibration compares coefficient vectors.
Residuals are scaled by the measured signal's RMS: they are relative errors.

Signals: ``theta1``, ``theta_s`` [rad] (M1–M2, MODEL.md §1), ``power`` P_m [W] (M12), ``thrust``
force x [N] (MODEL.md §3). All pure numpy; reading bags lives in :mod:`fish_twin.bag`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import Trajectory, periodic_steady_state

__all__ = ["SIGNALS", "HarmonicObservation", "harmonic_fit", "model_harmonics", "observation_residuals"]

SIGNALS = ("theta1", "theta_s", "power", "thrust")


def _design(phase: np.ndarray, harmonics: int) -> np.ndarray:
    h = np.arange(1, harmonics + 1)
    ph = np.asarray(phase, dtype=float)[:, None] * h[None, :]
    return np.concatenate([np.ones((ph.shape[0], 1)), np.cos(ph), np.sin(ph)], axis=1)


def harmonic_fit(phase: np.ndarray, values: np.ndarray, harmonics: int) -> np.ndarray:
    """Least-squares coefficients [a0, a1…aH, b1…bH] of ``values`` over the motor angle [rad]."""
    coeffs, *_ = np.linalg.lstsq(_design(phase, harmonics), np.asarray(values, dtype=float), rcond=None)
    return np.asarray(coeffs)


@dataclass(frozen=True)
class HarmonicObservation:
    """One steady recording: condition, each signal's coefficients and RMS (its scale)."""

    frequency_hz: float
    aes_stiffness: float
    pes_stiffness: float
    harmonics: int
    coefficients: Mapping[str, np.ndarray]
    rms: Mapping[str, float]
    samples: int = 0
    source: str = "<observation>"
    weights: Mapping[str, float] = field(default_factory=dict)
    group: str = ""
    """Cross-validation group: the recording (bag) a time block came from; empty = ``source``."""

    def labels(self) -> list[str]:
        """One label per residual, in order."""
        h = self.harmonics
        names = ["a0", *(f"a{k}" for k in range(1, h + 1)), *(f"b{k}" for k in range(1, h + 1))]
        return [f"{self.source}:{s}.{n}" for s in self.coefficients for n in names]


def _signals(traj: Trajectory, aes_stiffness: float) -> dict[str, np.ndarray]:
    ld = traj.loads
    return {"theta1": np.asarray(ld.theta1), "theta_s": np.asarray(ld.theta_s),
            "power": traj.motor_power(aes_stiffness), "thrust": np.asarray(ld.force_x)}


def model_harmonics(traj: Trajectory, index: int, aes_stiffness: float, harmonics: int,
                    names: Sequence[str]) -> dict[str, np.ndarray]:
    """Exact coefficients of one steady condition ``index`` of ``traj`` (uniform whole cycle)."""
    design = _design(traj.phase, harmonics)
    scale = np.concatenate([[1.0], np.full(2 * harmonics, 2.0)]) / traj.phase.size
    signals = _signals(traj, aes_stiffness)
    return {name: (design.T @ np.asarray(signals[name])[index]) * scale for name in names}


def observation_residuals(params: FishParams, observations: Sequence[HarmonicObservation],
                          warm_start: dict[tuple[float, float], tuple[float, float]] | None = None
                          ) -> tuple[np.ndarray, dict[tuple[float, float], tuple[float, float]]]:
    """(model − measured) coefficients / measured RMS × weight, all observations in one batch.

    Returns the residual vector (order of :meth:`HarmonicObservation.labels`) and the steady
    states found, keyed by (f, κ2), as a warm start for the next call.
    """
    if not observations:
        return np.zeros(0), {}
    f = np.array([o.frequency_hz for o in observations])
    k2 = np.array([o.pes_stiffness for o in observations])
    keys = list(zip(f.tolist(), k2.tolist(), strict=True))
    start = None
    if warm_start is not None and all(k in warm_start for k in keys):
        start = (np.array([warm_start[k][0] for k in keys]), np.array([warm_start[k][1] for k in keys]))
    traj = periodic_steady_state(params, f, k2, initial_state=start)
    q2, q2_rate = np.asarray(traj.state.q2), np.asarray(traj.state.q2_rate)
    solved = {k: (float(q2[i, 0]), float(q2_rate[i, 0])) for i, k in enumerate(keys)}
    out: list[np.ndarray] = []
    for i, obs in enumerate(observations):
        model = model_harmonics(traj, i, obs.aes_stiffness, obs.harmonics, list(obs.coefficients))
        for name, measured in obs.coefficients.items():
            w = obs.weights.get(name, 1.0)
            out.append(w * (model[name] - measured) / obs.rms[name])
    return np.concatenate(out), solved
