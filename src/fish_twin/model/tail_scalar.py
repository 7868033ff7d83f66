"""The drive and the free row M7 at one instant on Python floats: the live integrator's inner loop.

The generic functions (:func:`~fish_twin.model.kinematics.drive_from_motor` → :func:`~fish_twin.model.tail.fin_drive`,
:func:`~fish_twin.model.tail.fin_acceleration`, :func:`~fish_twin.model.tail.rk4_step`,
:func:`~fish_twin.model.tail.fin_drag_rate`) serve floats and arrays alike, and build the whole
drive with its named parts at every call; the live integrator calls them five times per command.
:class:`ScalarTail` holds the constants once and evaluates the same formulas for one instant:
M1 (eccentric), M2 (reel ratio), M3 (chord), M6 (fin drag, on §9's strips) and M7 (the fin's
moment balance about O2, with the PES damping extension). The operations are the generic
functions', in the same order, so the results are the same to the last bit
(``test/model/test_tail_scalar.py`` checks it for both hydrodynamics options, both chord modes
and PES damping).
"""

from __future__ import annotations

import math
from typing import cast

from fish_twin.model.kinematics import _SERIES_BELOW
from fish_twin.model.params import ChordLength, FishParams
from fish_twin.model.tail import FinDrive, TailConstants

__all__ = ["ScalarTail"]

_Floats7 = tuple[float, float, float, float, float, float, float]


class ScalarTail:
    """M1–M3 and M6–M7 at one instant, for one fish and PES stiffness κ2 [N m] (module docstring)."""

    def __init__(self, params: FishParams, tc: TailConstants, pes_stiffness: float) -> None:
        self.a = params.transmission.eccentric_ratio
        self.g = params.transmission.reel_ratio
        self.aes_length = params.spine.aes_length
        self.arc = params.model.chord_length is ChordLength.ARC
        self.k2 = pes_stiffness
        self.damping = tc.pes_damping
        self.mass_com = tc.fin_mass * tc.fin_com
        self.inertia_o2 = tc.fin_inertia_o2
        self.fin_normal_drag = tc.fin_normal_drag
        # Per strip: s_k [m], −½ρ c_d,2 S_y,2 w_k [kg/m], w_k.
        self.strips: tuple[tuple[float, float, float], ...] = tuple(
            (s, -(tc.fin_normal_drag * w), w) for s, w in zip(tc.strip_points, tc.strip_weights, strict=True))

    def fin_drive(self, phi: float, omega: float, alpha: float) -> FinDrive:
        """The drive terms of M7 at motor angle φm [rad], speed ω [rad/s], acceleration α [rad/s²].

        ``fin_drive(drive_from_motor(φm, ω, params, α))``, term for term.
        """
        a = self.a
        sin_m = math.sin(phi)
        s = a * sin_m
        cos_d = math.sqrt(1.0 - s * s)
        d1 = a * math.cos(phi) / cos_d
        d2 = a * (a * a - 1.0) * sin_m / (cos_d * cos_d * cos_d)
        reel_rate, reel_acc = omega * d1, omega * omega * d2 + alpha * d1    # M1 and its time derivatives
        g = self.g
        q1 = 0.5 * (g * math.asin(s))                                         # M2: q1 = β/2
        q1_rate, q1_acc = 0.5 * (g * reel_rate), 0.5 * g * reel_acc
        length = self.aes_length
        if not self.arc:                                                      # M3
            l1, dl1, d2l1 = length, 0.0, 0.0
        elif abs(q1) < _SERIES_BELOW:
            qq = q1 * q1
            l1, dl1, d2l1 = (length * (1.0 - qq / 6.0), length * (-q1 / 3.0 + qq * q1 / 30.0),
                             length * (-1.0 / 3.0 + qq / 10.0))
        else:
            sq, cq = math.sin(q1), math.cos(q1)
            l1, dl1, d2l1 = (length * sq / q1, length * (q1 * cq - sq) / (q1 * q1),
                             length * (-sq / q1 - 2.0 * cq / (q1 * q1) + 2.0 * sq / (q1 * q1 * q1)))
        chord_rate = dl1 * q1_rate
        chord_acc = d2l1 * q1_rate * q1_rate + dl1 * q1_acc
        return FinDrive(q1, q1_rate, q1_acc, l1 * q1_rate, chord_rate, chord_acc - l1 * q1_rate * q1_rate,
                        2.0 * chord_rate * q1_rate + l1 * q1_acc)

    def acceleration(self, fd: FinDrive, q2: float, v2: float) -> float:
        """q̈2 [rad/s²] from M7 at fin state q2 [rad], q̇2 [rad/s]: ``fin_acceleration``, term for term."""
        q1, q1_rate, q1_acc, hinge_speed, chord_rate, a_x, a_y = cast(_Floats7, fd)
        c, s = math.cos(q2), math.sin(q2)
        theta2_rate = q1_rate + v2
        v_n0 = hinge_speed * c - chord_rate * s
        a_o2_n = a_y * c - a_x * s
        moment = 0.0
        for s_k, drag_k, _ in self.strips:                                    # M6 on the strips (§9)
            v_nk = v_n0 + s_k * theta2_rate
            moment = moment + s_k * (drag_k * (v_nk * abs(v_nk)))
        return (moment - self.k2 * (q2 - q1) - self.damping * (theta2_rate - 2.0 * q1_rate)
                - self.mass_com * a_o2_n) / self.inertia_o2 - q1_acc

    def rk4(self, q: float, v: float, h: float, start: FinDrive, mid: FinDrive,
            end: FinDrive) -> tuple[float, float]:
        """One classical RK4 step of M7 over ``h`` [s]: ``rk4_step``, term for term; (q2 [rad], q̇2 [rad/s])."""
        acc = self.acceleration
        a1 = acc(start, q, v)
        q_b, v_b = q + 0.5 * h * v, v + 0.5 * h * a1
        a2 = acc(mid, q_b, v_b)
        q_c, v_c = q + 0.5 * h * v_b, v + 0.5 * h * a2
        a3 = acc(mid, q_c, v_c)
        q_d, v_d = q + h * v_c, v + h * a3
        a4 = acc(end, q_d, v_d)
        return (q + (h / 6.0) * (v + 2.0 * v_b + 2.0 * v_c + v_d),
                v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4))

    def drag_rate(self, fd: FinDrive, q2: float, v2: float) -> float:
        """The fin drag's damping rate |∂q̈2/∂q̇2| [1/s]: ``fin_drag_rate``, term for term."""
        _, q1_rate, _, hinge_speed, chord_rate, _, _ = cast(_Floats7, fd)
        c, s = math.cos(q2), math.sin(q2)
        theta2_rate = q1_rate + v2
        v_n0 = hinge_speed * c - chord_rate * s
        rate = 0.0
        for s_k, _, w_k in self.strips:
            rate += 2.0 * self.fin_normal_drag * w_k * s_k * s_k * abs(v_n0 + s_k * theta2_rate)
        return (rate + self.damping) / self.inertia_o2
