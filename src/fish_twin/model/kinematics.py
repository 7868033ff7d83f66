"""Prescribed drive kinematics: motor → eccentric → reel → AES bend (MODEL.md §2, M1–M3).

All functions are elementwise and accept Python floats or numpy arrays of any broadcastable
shape, so the same code serves the per-message node path and the vectorised batch integrator.
Angles in rad, rates in rad/s, accelerations in rad/s², lengths in m.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fish_twin.model.elementwise import arcsin, cos, sin, sqrt
from fish_twin.model.params import ChordLength, FishParams

__all__ = [
    "Drive",
    "ReelMotion",
    "chord_length",
    "drive_from_motor",
    "drive_from_reel",
    "motor_angle_from_reel",
    "reel_from_motor",
    "reel_from_motor_angle",
]

ArrayLike = float | np.ndarray

# Below this |q1| [rad] the chord ratio sin(q1)/q1 and its derivatives use their Taylor series.
_SERIES_BELOW = 1e-4


class ReelMotion(NamedTuple):
    """Reel angle and its time derivatives, plus the eccentric's local ratio when known.

    Attributes
    ----------
    angle : φD [rad]
    rate : φ̇D [rad/s]
    acceleration : φ̈D [rad/s²]
    ratio : dφD/dφm [-] (NaN when only the reel is known)
    """

    angle: ArrayLike
    rate: ArrayLike
    acceleration: ArrayLike
    ratio: ArrayLike


class Drive(NamedTuple):
    """Everything the tail dynamics and transmission need from the prescribed drive.

    q1 = θ1 = β/2 is the AES chord angle (MODEL.md §2); ``chord*`` is l1 (M3) with its time
    derivatives and ``chord_dq1`` = ∂l1/∂q1 (zero for the constant chord).
    """

    reel: ReelMotion
    beta: ArrayLike          # β [rad]
    beta_rate: ArrayLike     # β̇ [rad/s]
    q1: ArrayLike            # θ1 [rad]
    q1_rate: ArrayLike       # θ̇1 [rad/s]
    q1_acc: ArrayLike        # θ̈1 [rad/s²]
    chord: ArrayLike         # l1 [m]
    chord_rate: ArrayLike    # l̇1 [m/s]
    chord_acc: ArrayLike     # l̈1 [m/s²]
    chord_dq1: ArrayLike     # ∂l1/∂q1 [m/rad]


def reel_from_motor_angle(phi_m: ArrayLike, eccentric_ratio: float) -> tuple[ArrayLike, ArrayLike, ArrayLike]:
    """φD (M1) and its first two derivatives with respect to the motor angle φm.

    Returns
    -------
    (φD [rad], dφD/dφm [-], d²φD/dφm² [1/rad])
    """
    a = eccentric_ratio
    sin_m = sin(phi_m)
    s = a * sin_m
    cos_d = sqrt(1.0 - s * s)
    d1 = a * cos(phi_m) / cos_d
    d2 = a * (a * a - 1.0) * sin_m / (cos_d * cos_d * cos_d)
    return arcsin(s), d1, d2


def reel_from_motor(phi_m: ArrayLike, omega: ArrayLike, eccentric_ratio: float,
                    alpha: ArrayLike = 0.0) -> ReelMotion:
    """Reel motion from the motor angle φm [rad], speed ω [rad/s] and acceleration α [rad/s²].

    M1 with φ̇D = ω dφD/dφm and φ̈D = ω² d²φD/dφm² + α dφD/dφm (MODEL.md §2).
    """
    angle, d1, d2 = reel_from_motor_angle(phi_m, eccentric_ratio)
    return ReelMotion(angle, omega * d1, omega * omega * d2 + alpha * d1, d1)


def motor_angle_from_reel(reel_angle: ArrayLike, reel_rate: ArrayLike,
                          eccentric_ratio: float) -> ArrayLike:
    """Invert M1 for φm in (−π, π], choosing the branch from the sign of φ̇D (ω > 0).

    cos φm has the sign of φ̇D because dφD/dφm = a cos φm / cos φD and ω > 0.
    """
    if type(reel_angle) is float and type(reel_rate) is float:
        sm = min(1.0, max(-1.0, math.sin(reel_angle) / eccentric_ratio))
        return math.atan2(sm, math.copysign(math.sqrt(1.0 - sm * sm), reel_rate if reel_rate else 1.0))
    sin_m = np.clip(np.sin(reel_angle) / eccentric_ratio, -1.0, 1.0)
    cos_m = np.sqrt(1.0 - sin_m * sin_m) * np.where(np.asarray(reel_rate) < 0.0, -1.0, 1.0)
    result: ArrayLike = np.arctan2(sin_m, cos_m)
    return result


def chord_length(q1: ArrayLike, aes_length: float,
                 mode: ChordLength) -> tuple[ArrayLike, ArrayLike, ArrayLike]:
    """Chord l1 (M3) and its first two derivatives with respect to q1 = β/2.

    ``constant``: l1 = l_T1. ``arc``: l1 = 2 l_T1 sin(β/2)/β = l_T1 sin(q1)/q1.

    Returns
    -------
    (l1 [m], ∂l1/∂q1 [m/rad], ∂²l1/∂q1² [m/rad²])
    """
    if mode is ChordLength.CONSTANT:
        if type(q1) is float:
            return aes_length, 0.0, 0.0
        zero = np.zeros_like(np.asarray(q1, dtype=float))
        return aes_length + zero, zero, zero
    if type(q1) is float:
        if abs(q1) < _SERIES_BELOW:
            q2 = q1 * q1
            return (aes_length * (1.0 - q2 / 6.0), aes_length * (-q1 / 3.0 + q2 * q1 / 30.0),
                    aes_length * (-1.0 / 3.0 + q2 / 10.0))
        sq, cq = math.sin(q1), math.cos(q1)
        return (aes_length * sq / q1, aes_length * (q1 * cq - sq) / (q1 * q1),
                aes_length * (-sq / q1 - 2.0 * cq / (q1 * q1) + 2.0 * sq / (q1 * q1 * q1)))
    q = np.asarray(q1, dtype=float)
    small = np.abs(q) < _SERIES_BELOW
    qs = np.where(small, 1.0, q)
    sin_q, cos_q = np.sin(qs), np.cos(qs)
    q2 = q * q
    f = np.where(small, 1.0 - q2 / 6.0, sin_q / qs)
    f1 = np.where(small, -q / 3.0 + q2 * q / 30.0, (qs * cos_q - sin_q) / (qs * qs))
    f2 = np.where(small, -1.0 / 3.0 + q2 / 10.0,
                  -sin_q / qs - 2.0 * cos_q / (qs * qs) + 2.0 * sin_q / (qs * qs * qs))
    return aes_length * f, aes_length * f1, aes_length * f2


def drive_from_reel(reel: ReelMotion, params: FishParams) -> Drive:
    """The tail drive from the reel motion: β = g φD (M2), q1 = β/2, chord (M3)."""
    g = params.transmission.reel_ratio
    beta = g * reel.angle
    beta_rate = g * reel.rate
    q1, q1_rate, q1_acc = 0.5 * beta, 0.5 * beta_rate, 0.5 * g * reel.acceleration
    l1, dl1, d2l1 = chord_length(q1, params.spine.aes_length, params.model.chord_length)
    return Drive(reel, beta, beta_rate, q1, q1_rate, q1_acc,
                 l1, dl1 * q1_rate, d2l1 * q1_rate * q1_rate + dl1 * q1_acc, dl1)


def drive_from_motor(phi_m: ArrayLike, omega: ArrayLike, params: FishParams,
                     alpha: ArrayLike = 0.0) -> Drive:
    """The tail drive from the motor angle φm [rad], speed ω [rad/s], acceleration α [rad/s²]."""
    return drive_from_reel(reel_from_motor(phi_m, omega, params.transmission.eccentric_ratio, alpha),
                           params)
