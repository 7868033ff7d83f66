"""Tail dynamics: two-link Lagrangian with Morison added mass and quadratic drag (M4–M8, §9).

Link 1 is the AES chord from the tail base O (angle q1 = θ1 = β/2, prescribed by the drive);
link 2 is the PES + caudal fin hinged at O2 = l1·e(q1) (angle q2 relative to the chord, free).
Added mass sits on the mass-matrix side, M_i = m_i (1 + c_m,i) (MODEL.md §3).

The equations are written in Newton–Euler form in the fin frame (e2, n2), which is the
Lagrangian's free row (M7) and, by virtual work along q1, its driven row (M8); with a
constant chord they are term for term M7–M8, and they stay exact for the arc chord (M3),
whose l1 depends on q1. Hydrodynamics ``morison`` applies the fin drag at its centre of mass;
``morison_reactive`` applies strip drag at Gauss points and the Lighthill trailing-edge force
(MODEL.md §9). The morison case is the one-point strip at l_c2 with no reactive force, so both
options run the same code.

Every function is elementwise over numpy arrays (or floats) of broadcastable shapes.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from fish_twin.model.elementwise import cos, signed_square, sin
from fish_twin.model.kinematics import ArrayLike, Drive
from fish_twin.model.params import FishParams, Hydrodynamics

__all__ = ["FIN_STEP_LIMIT", "FinDrive", "TailConstants", "TailLoads", "TailState", "fin_acceleration", "fin_drag_rate",
           "fin_drive", "max_fin_step", "rk4_step", "tail_loads"]

FIN_STEP_LIMIT = 0.25
"""Largest RK4 step h as ω_n h, ω_n = sqrt(κ2/(I2 + M2 l_c2²)) the fin's natural frequency [rad/s].

One rule for every integrator (steady state, from rest, live): RK4 on the free row M7 is then
accurate to ~1e-6 per fin period and far inside its stability limit (ω_n h ≈ 2.8)."""


@functools.lru_cache(maxsize=16)
def _gauss_legendre(n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Gauss–Legendre nodes and weights on [−1, 1] (computed once per n)."""
    nodes, weights = np.polynomial.legendre.leggauss(n)
    return tuple(float(x) for x in nodes), tuple(float(w) for w in weights)


def max_fin_step(tc: TailConstants, pes_stiffness: Any) -> Any:
    """The largest step h = FIN_STEP_LIMIT / ω_n [s] for PES stiffness κ2 [N m] (scalar or array).

    With PES damping c_s the rate c_s/(I2 + M2 l_c2²) counts as a frequency too (RK4's real-axis
    stability limit is 2.78): h ≤ FIN_STEP_LIMIT / max(ω_n, c_s/(I2 + M2 l_c2²)).
    """
    omega_n = np.sqrt(np.asarray(pes_stiffness, dtype=float) / tc.fin_inertia_o2)
    return FIN_STEP_LIMIT / np.maximum(omega_n, tc.pes_damping / tc.fin_inertia_o2)


class TailState(NamedTuple):
    """Free state of the tail: q2 [rad] (fin angle relative to the chord) and q̇2 [rad/s]."""

    q2: ArrayLike
    q2_rate: ArrayLike


@dataclass(frozen=True)
class TailConstants:
    """Constants of the tail equations, derived once from a :class:`FishParams`.

    Attributes use SI units; ``strip_points``/``strip_weights`` are the fin's drag application
    points s_k [m] from O2 and weights w_k (Σ w_k = 1).
    """

    half_rho: float
    link1_inertia_o: float      # I1 + M1 l_c1² [kg m²] about O
    link1_com: float            # l_c1 [m]
    link1_added_mass: float     # c_m,1 m1 [kg]
    link1_normal_drag: float    # ½ρ c_d,1 S_y,1 [kg/m]
    fin_mass: float             # M2 = m2 (1 + c_m,2) [kg]
    fin_added_mass: float       # c_m,2 m2 [kg]
    fin_com: float              # l_c2 [m]
    fin_inertia: float          # I2 [kg m²]
    fin_inertia_o2: float       # I2 + M2 l_c2² [kg m²]
    fin_normal_drag: float      # ½ρ c_d,2 S_y,2 [kg/m]
    fin_tangential_drag: float  # ½ρ c_f,2 S_x,2 [kg/m]
    strip_points: tuple[float, ...]
    strip_weights: tuple[float, ...]
    trailing_edge: float        # l2f [m]
    half_te_added_mass: float   # ½ m_TE [kg/m]
    pes_damping: float = 0.0    # c_s [N m s], PES joint torque c_s θ̇s (extension, 0 = the paper's model)

    @classmethod
    def from_params(cls, params: FishParams) -> TailConstants:
        """Build the constants for ``params.model.hydrodynamics`` (MODEL.md §3, §9)."""
        l1p, l2p, rho = params.aes_link, params.fin_link, params.fluid.density
        reactive = params.model.hydrodynamics is Hydrodynamics.MORISON_REACTIVE
        if reactive:
            r = params.reactive
            nodes, weights = _gauss_legendre(r.gauss_points)
            points = tuple(0.5 * r.fin_length * (x + 1.0) for x in nodes)
            wts = tuple(0.5 * w for w in weights)
            edge, half_mte = r.fin_length, 0.5 * r.trailing_edge_added_mass
        else:
            points, wts, edge, half_mte = (l2p.com_distance,), (1.0,), l2p.com_distance, 0.0
        m1, m2 = l1p.total_mass, l2p.total_mass
        return cls(
            half_rho=0.5 * rho,
            link1_inertia_o=l1p.inertia + m1 * l1p.com_distance**2,
            link1_com=l1p.com_distance,
            link1_added_mass=l1p.added_mass_coefficient * l1p.mass,
            link1_normal_drag=0.5 * rho * l1p.normal_drag_area,
            fin_mass=m2,
            fin_added_mass=l2p.added_mass_coefficient * l2p.mass,
            fin_com=l2p.com_distance,
            fin_inertia=l2p.inertia,
            fin_inertia_o2=l2p.inertia + m2 * l2p.com_distance**2,
            fin_normal_drag=0.5 * rho * l2p.normal_drag_area,
            fin_tangential_drag=0.5 * rho * l2p.tangential_drag_area,
            strip_points=points,
            strip_weights=wts,
            trailing_edge=edge,
            half_te_added_mass=half_mte,
            pes_damping=params.spine.pes_damping,
        )


class FinDrive(NamedTuple):
    """The part of the drive the free row M7 needs, computed once per drive instant.

    ``a_o2_x``, ``a_o2_y`` are the hinge acceleration in frame 1: (l̈1 − l1 q̇1², 2 l̇1 q̇1 + l1 q̈1).
    """

    q1: ArrayLike
    q1_rate: ArrayLike
    q1_acc: ArrayLike
    hinge_speed: ArrayLike   # l1 q̇1 [m/s], the hinge's speed across the chord
    chord_rate: ArrayLike    # l̇1 [m/s]
    a_o2_x: ArrayLike        # [m/s²]
    a_o2_y: ArrayLike        # [m/s²]


def fin_drive(drive: Drive) -> FinDrive:
    """Precompute the drive terms of M7 (they do not depend on the fin's state)."""
    l1, w1 = drive.chord, drive.q1_rate
    return FinDrive(drive.q1, w1, drive.q1_acc, l1 * w1, drive.chord_rate,
                    drive.chord_acc - l1 * w1 * w1, 2.0 * drive.chord_rate * w1 + l1 * drive.q1_acc)


class _FinKinematics(NamedTuple):
    cos_q2: ArrayLike
    sin_q2: ArrayLike
    theta2_rate: ArrayLike
    v_n0: ArrayLike         # v_O2 · n2 [m/s]
    a_o2_n: ArrayLike       # a_O2 · n2 [m/s²]


def _fin_kinematics(fd: FinDrive, q2: ArrayLike, q2_rate: ArrayLike) -> _FinKinematics:
    c, s = cos(q2), sin(q2)
    return _FinKinematics(c, s, fd.q1_rate + q2_rate,
                          fd.hinge_speed * c - fd.chord_rate * s,
                          fd.a_o2_y * c - fd.a_o2_x * s)


def _fin_normal_drag(tc: TailConstants, k: _FinKinematics) -> tuple[ArrayLike, ArrayLike, ArrayLike]:
    """Fin normal drag (M6, or §9 strip drag): force along n2 [N], moment about O2 [N m], power [W]."""
    normal: ArrayLike = 0.0
    moment: ArrayLike = 0.0
    power: ArrayLike = 0.0
    for s_k, w_k in zip(tc.strip_points, tc.strip_weights, strict=True):
        v_nk = k.v_n0 + s_k * k.theta2_rate
        f_nk = -(tc.fin_normal_drag * w_k) * signed_square(v_nk)
        normal = normal + f_nk
        moment = moment + s_k * f_nk
        power = power + f_nk * v_nk
    return normal, moment, power


def fin_drag_rate(tc: TailConstants, fd: FinDrive, q2: float, q2_rate: float) -> float:
    """The fin drag's damping rate |∂q̈2/∂q̇2| [1/s] at one state (scalar).

    Quadratic drag (M6, §9) damps the fin at a rate that grows with the fin's speed through the
    water: 2 Σ_k ½ρ c_d,2 S_y,2 w_k s_k² |v_n,k| / (I2 + M2 l_c2²). An explicit step h must keep
    this rate × h of order one, or RK4 goes unstable at high relative speed.
    """
    k = _fin_kinematics(fd, q2, q2_rate)
    rate = 0.0
    for s_k, w_k in zip(tc.strip_points, tc.strip_weights, strict=True):
        rate += 2.0 * tc.fin_normal_drag * w_k * s_k * s_k * abs(float(k.v_n0 + s_k * k.theta2_rate))
    return (rate + tc.pes_damping) / tc.fin_inertia_o2


def _theta2_acc(tc: TailConstants, pes_stiffness: ArrayLike, fd: FinDrive, q2: ArrayLike,
                k: _FinKinematics, drag_moment: ArrayLike) -> ArrayLike:
    # M7 as the fin's moment balance about O2: (I2 + M2 l_c2²) θ̈2 + M2 l_c2 a_O2·n2 = Q2 − κ2 θs.
    # Tangential drag and the Lighthill force act along e2, through O2: no moment here (§9).
    # PES damping (extension): −c_s θ̇s with θ̇s = q̇2 − q̇1 = θ̇2 − 2 q̇1, like the spring's −κ2 θs.
    return (drag_moment - pes_stiffness * (q2 - fd.q1) - tc.pes_damping * (k.theta2_rate - 2.0 * fd.q1_rate)
            - tc.fin_mass * tc.fin_com * k.a_o2_n) / tc.fin_inertia_o2


def fin_acceleration(tc: TailConstants, pes_stiffness: ArrayLike, fd: FinDrive,
                     q2: ArrayLike, q2_rate: ArrayLike) -> ArrayLike:
    """q̈2 [rad/s²] from the free row M7 — the right-hand side of the tail ODE.

    Parameters
    ----------
    tc : tail constants
    pes_stiffness : κ2 [N m]
    fd : prescribed drive at this instant (:func:`fin_drive`)
    q2, q2_rate : free state [rad], [rad/s]
    """
    k = _fin_kinematics(fd, q2, q2_rate)
    moment = _fin_normal_drag(tc, k)[1]
    return _theta2_acc(tc, pes_stiffness, fd, q2, k, moment) - fd.q1_acc


def rk4_step(tc: TailConstants, pes_stiffness: ArrayLike, state: TailState, step_s: float | ArrayLike,
             drive_start: FinDrive, drive_mid: FinDrive, drive_end: FinDrive) -> TailState:
    """One classical Runge–Kutta step of the free row M7 over ``step_s`` seconds.

    The drive is prescribed, so it is passed at the start, middle and end of the step.
    """
    h = step_s
    q, v = state
    a1 = fin_acceleration(tc, pes_stiffness, drive_start, q, v)
    q_b, v_b = q + 0.5 * h * v, v + 0.5 * h * a1
    a2 = fin_acceleration(tc, pes_stiffness, drive_mid, q_b, v_b)
    q_c, v_c = q + 0.5 * h * v_b, v + 0.5 * h * a2
    a3 = fin_acceleration(tc, pes_stiffness, drive_mid, q_c, v_c)
    q_d, v_d = q + h * v_c, v + h * a3
    a4 = fin_acceleration(tc, pes_stiffness, drive_end, q_d, v_d)
    return TailState(q + (h / 6.0) * (v + 2.0 * v_b + 2.0 * v_c + v_d),
                     v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4))


class TailLoads(NamedTuple):
    """Tail outputs at one instant (MODEL.md §3). Forces in the world frame unless noted.

    Attributes
    ----------
    joint_torque : τJ1, the equivalent joint torque of the driven row M8 [N m]
    q2_acc : q̈2 [rad/s²]
    theta1, theta2, theta_s : θ1 = q1, θ2 = q1 + q2, θs = q2 − q1 [rad]
    theta1_rate, theta2_rate, theta_s_rate : their rates [rad/s]
    force_x : thrust, x of F_ad,1 + F_ad,2 [N] (negative = forward)
    force_y : lateral hydrodynamic force [N]
    moment_z : hydrodynamic moment about O [N m]
    fin_axial_force : x-component in frame 1 of F_ad,2 [N] (its peak |·| is F_cr, M18)
    drag_power : power of all drag forces and of the PES damping (extension) [W] (≤ 0)
    kinetic_energy : E_k (M4) [J];  potential_energy : E_p = ½ κ2 θs² (M5) [J]
    """

    joint_torque: ArrayLike
    q2_acc: ArrayLike
    theta1: ArrayLike
    theta2: ArrayLike
    theta_s: ArrayLike
    theta1_rate: ArrayLike
    theta2_rate: ArrayLike
    theta_s_rate: ArrayLike
    force_x: ArrayLike
    force_y: ArrayLike
    moment_z: ArrayLike
    fin_axial_force: ArrayLike
    drag_power: ArrayLike
    kinetic_energy: ArrayLike
    potential_energy: ArrayLike


def tail_loads(tc: TailConstants, pes_stiffness: ArrayLike, drive: Drive,
               q2: ArrayLike, q2_rate: ArrayLike) -> TailLoads:
    """Joint torque (M8), hydrodynamic wrench, thrust, F_cr force and energies at one instant."""
    fd = fin_drive(drive)
    k = _fin_kinematics(fd, q2, q2_rate)
    f_n, drag_moment, drag_power = _fin_normal_drag(tc, k)
    th2_acc = _theta2_acc(tc, pes_stiffness, fd, q2, k, drag_moment)
    c, s = k.cos_q2, k.sin_q2
    q1, w1, l1 = drive.q1, drive.q1_rate, drive.chord
    theta_s = q2 - q1

    # Axial (e2) forces: tangential drag (M6) and the Lighthill reactive force ½ m_TE v_lat² (§9).
    v_t = fd.chord_rate * c + fd.hinge_speed * s
    f_t = -tc.fin_tangential_drag * signed_square(v_t)
    drag_power = drag_power + f_t * v_t
    if tc.half_te_added_mass:
        v_lat = k.v_n0 + tc.trailing_edge * k.theta2_rate
        f_t = f_t - tc.half_te_added_mass * v_lat * v_lat

    # Fin centre-of-mass acceleration in the fin frame, from a_O2 and the rotation about O2.
    a2_t = fd.a_o2_x * c + fd.a_o2_y * s - tc.fin_com * k.theta2_rate * k.theta2_rate
    a2_n = k.a_o2_n + tc.fin_com * th2_acc

    # ∂r/∂q1 for a fin point at s, in the fin frame: (ct, cn + s) (virtual work along q1).
    ct = l1 * s + drive.chord_dq1 * c
    cn = l1 * c - drive.chord_dq1 * s
    inertial = (tc.link1_inertia_o * drive.q1_acc + tc.fin_inertia * th2_acc
                + tc.fin_mass * (a2_t * ct + a2_n * (cn + tc.fin_com)))
    v1 = tc.link1_com * w1
    f1_drag = -tc.link1_normal_drag * signed_square(v1)
    q1_drag = tc.link1_com * f1_drag + f_t * ct + f_n * cn + drag_moment
    theta_s_rate = q2_rate - w1
    # The PES spring and damper act on q1 through θs = q2 − q1: generalised force +κ2 θs + c_s θ̇s.
    joint_torque = inertial - pes_stiffness * theta_s - tc.pes_damping * theta_s_rate - q1_drag

    # Hydrodynamic force on each link: added mass at the centre of mass plus drag (§3).
    fin_t = -tc.fin_added_mass * a2_t + f_t
    fin_n = -tc.fin_added_mass * a2_n + f_n
    link1_x = tc.link1_added_mass * tc.link1_com * w1 * w1        # −c_m m a1 along e1
    link1_y = -tc.link1_added_mass * tc.link1_com * drive.q1_acc + f1_drag
    fin_x1 = fin_t * c - fin_n * s
    fin_y1 = fin_t * s + fin_n * c
    cq1, sq1 = cos(q1), sin(q1)
    fx1, fy1 = link1_x + fin_x1, link1_y + fin_y1
    # Moment about O: link 1 at l_c1 e1; fin forces at O2 + s e2 (O2 = l1 e1).
    moment_z = (tc.link1_com * link1_y + l1 * fin_y1
                - tc.fin_com * tc.fin_added_mass * a2_n + drag_moment)

    v2_n = k.v_n0 + tc.fin_com * k.theta2_rate        # fin centre-of-mass velocity along n2
    kinetic = 0.5 * (tc.link1_inertia_o * w1 * w1 + tc.fin_inertia * k.theta2_rate ** 2
                     + tc.fin_mass * (v_t * v_t + v2_n * v2_n))
    return TailLoads(
        joint_torque=joint_torque,
        q2_acc=th2_acc - drive.q1_acc,
        theta1=q1,
        theta2=q1 + q2,
        theta_s=theta_s,
        theta1_rate=w1,
        theta2_rate=k.theta2_rate,
        theta_s_rate=theta_s_rate,
        force_x=fx1 * cq1 - fy1 * sq1,
        force_y=fx1 * sq1 + fy1 * cq1,
        moment_z=moment_z,
        fin_axial_force=fin_x1,
        drag_power=f1_drag * v1 + drag_power - tc.pes_damping * theta_s_rate * theta_s_rate,
        kinetic_energy=kinetic,
        potential_energy=0.5 * pes_stiffness * theta_s * theta_s,
    )
