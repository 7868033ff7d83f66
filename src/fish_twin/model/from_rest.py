"""From-rest runs of many conditions at once, on one common time grid (M1–M8).

:func:`steady_state.simulate_from_rest` puts N steps in every motor cycle, which needs one
frequency per batch. Calibration targets ask for from-rest windows at many frequencies, so here
every condition (f, κ2) shares the time step h instead: the drive is evaluated at each RK4 stage
time t = j h/2 for each condition's own motor phase ω t, and all conditions integrate as one
numpy batch through the same right-hand side (:func:`tail.rk4_step`). With numba each condition
runs through the compiled kernel instead (:mod:`tail_kernel`, the same arithmetic), its drive
tabulated at the stage times with ω = 1, so the kernel's ω-scaling is the identity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fish_twin.model import tail_kernel
from fish_twin.model.kinematics import ReelMotion, drive_from_reel, reel_from_motor_angle
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import _as_batch, _integrate
from fish_twin.model.tail import FinDrive, TailConstants, fin_drive, max_fin_step

__all__ = ["FromRest", "from_rest_batch", "from_rest_step"]

_STEPS_PER_CYCLE = 128
"""Fewest steps per motor cycle at the highest frequency of the batch."""


@dataclass(frozen=True)
class FromRest:
    """Angles from rest on the common grid ``time`` (K,) [s]; angle arrays are (B, K) [rad]."""

    frequency_hz: np.ndarray
    pes_stiffness: np.ndarray
    time: np.ndarray
    theta1: np.ndarray
    theta2: np.ndarray
    theta_s: np.ndarray

    def amplitudes(self) -> dict[str, np.ndarray]:
        """Half peak-to-peak over the whole window of θ1, θ2, θs [rad], each (B,)."""
        return {name: 0.5 * np.ptp(getattr(self, name), axis=-1) for name in ("theta1", "theta2", "theta_s")}


def from_rest_step(params: FishParams, frequency_hz: Any, pes_stiffness: Any) -> float:
    """The common step h [s]: ω_n h ≤ FIN_STEP_LIMIT for every condition and ≥ 128 steps per motor cycle."""
    f, k2 = _as_batch(frequency_hz, pes_stiffness)
    tc = TailConstants.from_params(params)
    return min(float(np.min(max_fin_step(tc, k2))), 1.0 / (_STEPS_PER_CYCLE * float(np.max(f))))


def from_rest_batch(params: FishParams, frequency_hz: Any, pes_stiffness: Any, duration_s: float, *,
                    step_s: float | None = None) -> FromRest:
    """Integrate every (f [Hz], κ2 [N m]) from rest (q2 = q̇2 = 0, φm = 0 at t = 0) over ``duration_s``.

    Samples at t = k h for k = 0 … floor(duration_s / h); the step ``h`` defaults to
    :func:`from_rest_step`. θ1 = q1 = β/2 (M1–M2), θ2 = q1 + q2, θs = q2 − q1 (MODEL.md §1).
    """
    if not duration_s > 0.0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    f, k2 = _as_batch(frequency_hz, pes_stiffness)
    h = from_rest_step(params, f, k2) if step_s is None else float(step_s)
    n = math.floor(duration_s / h + 1e-9)
    tc = TailConstants.from_params(params)
    omega = 2.0 * math.pi * f
    t_stage = np.arange(2 * n + 1) * (0.5 * h)
    phases = t_stage[:, None] * omega[None, :]
    angle, d1, d2 = reel_from_motor_angle(phases, params.transmission.eccentric_ratio)
    w = omega[None, :]
    drive = drive_from_reel(ReelMotion(angle, np.asarray(d1) * w, np.asarray(d2) * w * w, d1), params)
    fd = fin_drive(drive)
    if tail_kernel.AVAILABLE:
        q2 = _integrate_compiled(tc, k2, h, fd, n)
    else:
        stages = [FinDrive(*(np.asarray(x)[j] if np.ndim(x) else x for x in fd)) for j in range(2 * n + 1)]
        q_end, _, qs, _ = _integrate(tc, k2, np.zeros_like(f), np.zeros_like(f), np.full_like(f, h),
                                     stages, n, record=True)
        q2 = np.stack([*qs, q_end], axis=1)
    q1 = np.ascontiguousarray(np.asarray(drive.q1)[0::2].T)
    return FromRest(frequency_hz=f, pes_stiffness=k2, time=t_stage[0::2], theta1=q1,
                    theta2=q1 + q2, theta_s=q2 - q1)


def _integrate_compiled(tc: TailConstants, k2: np.ndarray, h: float, fd: FinDrive, n: int) -> np.ndarray:
    """q2 (B, n + 1) [rad] from rest, one kernel call per condition over its tabulated drive.

    ``fd`` holds (2n + 1, B) arrays (or scalars) at the stage times t = j h/2; step k reads
    stages 2k, 2k + 1, 2k + 2, so the kernel's index never wraps.
    """
    batch = k2.size
    table = np.stack([np.broadcast_to(np.asarray(x, dtype=float), (2 * n + 1, batch)) for x in fd])
    q2 = np.empty((batch, n + 1))
    one, zero = np.ones(1), np.zeros(1)
    for b in range(batch):
        q_end, _, out_q, _ = tail_kernel.integrate(
            zero, zero, np.zeros(1, dtype=np.int64), np.full(1, h), k2[b:b + 1], one,
            np.ascontiguousarray(table[:, :, b]), n, np.asarray(tc.strip_points), np.asarray(tc.strip_weights),
            tc.fin_normal_drag, tc.fin_mass * tc.fin_com, tc.fin_inertia_o2, True, tc.pes_damping)
        q2[b, :n] = out_q[:, 0]
        q2[b, n] = q_end[0]
    return q2
