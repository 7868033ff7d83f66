"""Wire → reel → motor: torque, power and the split P_m = A + κ1·B (M9–M12, MODEL.md §5).

Elementwise over floats or numpy arrays. Units: N m, W, J, rad, rad/s.
"""

from __future__ import annotations

from typing import NamedTuple

from fish_twin.model.kinematics import ArrayLike, Drive
from fish_twin.model.params import FishParams, ModelConvention

__all__ = ["PowerSplit", "aes_energy", "aes_moment", "motor_power", "motor_torque", "power_split"]


class PowerSplit(NamedTuple):
    """P_m = A + κ1·B (MODEL.md §5).

    A = (g c_J τJ1 + s_J J φ̈D) φ̇D [W] does not depend on κ1; B = g β φ̇D = d(½β²)/dt [rad²/s],
    so κ1·B is the AES's share of the motor power.
    """

    a: ArrayLike
    b: ArrayLike


def _convention(params: FishParams, convention: ModelConvention | None) -> ModelConvention:
    return params.model.model_convention if convention is None else convention


def aes_moment(aes_stiffness: ArrayLike, beta: ArrayLike) -> ArrayLike:
    """T_e1 = κ1 β, the AES bending moment [N m] (M9)."""
    return aes_stiffness * beta


def aes_energy(aes_stiffness: ArrayLike, beta: ArrayLike) -> ArrayLike:
    """E_aes = ½ κ1 β², the energy stored in the AES [J] (M9)."""
    return 0.5 * aes_stiffness * beta * beta


def _reel_torque(joint_torque: ArrayLike, drive: Drive, aes_stiffness: ArrayLike,
                 params: FishParams, convention: ModelConvention) -> ArrayLike:
    # M10: T_wire,eq = c_J τJ1 + T_e1;  T_wire,r = g T_wire,eq;  M11 adds s_J J φ̈D.
    wire_eq = convention.joint_torque_factor * joint_torque + aes_moment(aes_stiffness, drive.beta)
    return (params.transmission.reel_ratio * wire_eq
            + convention.reel_inertia_sign * params.transmission.drive_inertia * drive.reel.acceleration)


def motor_torque(joint_torque: ArrayLike, drive: Drive, aes_stiffness: ArrayLike, params: FishParams,
                 convention: ModelConvention | None = None) -> ArrayLike:
    """T_m = (T_wire,r + s_J J φ̈D) · dφD/dφm [N m] (M10–M11).

    Needs the eccentric ratio dφD/dφm (``drive.reel.ratio``), i.e. a known motor angle.
    """
    conv = _convention(params, convention)
    return _reel_torque(joint_torque, drive, aes_stiffness, params, conv) * drive.reel.ratio


def motor_power(joint_torque: ArrayLike, drive: Drive, aes_stiffness: ArrayLike, params: FishParams,
                convention: ModelConvention | None = None) -> ArrayLike:
    """P_m = T_m ω [W] (M12), computed as (T_wire,r + s_J J φ̈D) φ̇D so the reel alone suffices."""
    conv = _convention(params, convention)
    return _reel_torque(joint_torque, drive, aes_stiffness, params, conv) * drive.reel.rate


def power_split(joint_torque: ArrayLike, drive: Drive, params: FishParams,
                convention: ModelConvention | None = None) -> PowerSplit:
    """A(t) and B(t) of P_m = A + κ1·B (MODEL.md §5)."""
    conv = _convention(params, convention)
    rate = drive.reel.rate
    a = _reel_torque(joint_torque, drive, 0.0, params, conv) * rate
    b = params.transmission.reel_ratio * drive.beta * rate
    return PowerSplit(a, b)
