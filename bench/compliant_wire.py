"""The tail with a compliant wire: β becomes a degree of freedom (issue 12, a screened extension).

The printed model lets the wire impose β = g φD (M2) whatever the load, so κ1 never changes the
motion and P_m = A + κ1 B (MODEL.md §5). A wire pair that stretches under load acts as a torsion
spring K_w [N m/rad] between the commanded bend β_c = g φD and the AES bend β: the wire moment on
the AES is K_w (β_c − β), and M10's balance of moments becomes the driven row's equation of motion

    K_w (β_c − β) = c_J τJ1(q, q̇, q̈) + κ1 β,   β = 2 q1,                        (W1)

with τJ1 the equivalent joint torque of M8 (affine in q̈1 once M7 is solved for q̈2), integrated
together with the free row M7 for q2. The motor power is M11–M12 with the wire moment in place of
c_J τJ1 + κ1 β:

    P_m = (g K_w (β_c − β) + s_J J φ̈D) φ̇D.                                       (W2)

As K_w → ∞, β → β_c and (W1)–(W2) are M7–M12 again. Statics (τJ1 = 0) give
β = K_w β_c/(K_w + κ1), so the motor's stall limit M17 becomes κ1 K_w/(K_w + κ1) ≤ κ1_max,rigid.

This is a prototype for screening, on numpy (no compiled path), with the constant chord only.
It is not part of the package: κ1 changes the motion here, so κ1* needs one steady state per κ1
(a search), and the live tuner's A = P_meas − κ1 B would no longer hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fish_twin.model.kinematics import Drive, reel_from_motor_angle
from fish_twin.model.params import ChordLength, FishParams
from fish_twin.model.steady_state import steps_per_cycle_each
from fish_twin.model.stiffness import aes_stiffness_max, aes_stiffness_min
from fish_twin.model.tail import TailConstants, max_fin_step, tail_loads

STEP_LIMIT = 0.3
"""Largest Newton step of the shooting, in rad of the scaled state (angles, angular rates / ω)."""
WIRE_STEP_LIMIT = 0.25
"""Largest RK4 step as ω_w h, ω_w the AES-on-wire mode's natural frequency (as FIN_STEP_LIMIT)."""


@dataclass(frozen=True)
class Batch:
    """Conditions integrated together: arrays (E,) of f [Hz], κ2 [N m], κ1 [N m]."""

    frequency_hz: np.ndarray
    pes_stiffness: np.ndarray
    aes_stiffness: np.ndarray

    @property
    def omega(self) -> np.ndarray:
        return 2.0 * math.pi * self.frequency_hz

    def take(self, index: np.ndarray) -> Batch:
        return Batch(self.frequency_hz[index], self.pes_stiffness[index], self.aes_stiffness[index])


@dataclass(frozen=True)
class Cycle:
    """One steady cycle per condition, N samples (endpoint excluded); arrays (E, N)."""

    phase: np.ndarray          # (N,) motor angle [rad]
    theta1: np.ndarray
    theta2: np.ndarray
    beta: np.ndarray
    power: np.ndarray          # P_m (W2) [W]
    joint_torque: np.ndarray   # τJ1 [N m]
    thrust: np.ndarray         # x force on the body [N]
    fin_axial_force: np.ndarray
    drag_power: np.ndarray     # drag (M6, §9 strips) [W] (≤ 0)
    reactive_power: np.ndarray  # the Lighthill force's power, −½ m_TE v_lat² v_t (§9) [W]
    wire_power: np.ndarray     # K_w (β_c − β) β̇, the wire's power into the tail and AES [W]
    residual: np.ndarray       # (E,) half-period shooting residual
    start: np.ndarray          # (4, E) the state (q1, q̇1, q2, q̇2) at φm = 0


class CompliantTail:
    """M7 + (W1) for a fish ``params`` and wire stiffness K_w [N m/rad] (module docstring)."""

    def __init__(self, params: FishParams, wire_stiffness: float) -> None:
        if params.model.chord_length is not ChordLength.CONSTANT:
            raise ValueError("the compliant-wire prototype has the constant chord only")
        if not wire_stiffness > 0.0:
            raise ValueError(f"wire stiffness must be > 0, got {wire_stiffness}")
        self.params = params
        self.kw = float(wire_stiffness)
        self.tc = TailConstants.from_params(params)
        conv = params.model.model_convention
        self.cj, self.sj = conv.joint_torque_factor, conv.reel_inertia_sign
        self.a, self.g = params.transmission.eccentric_ratio, params.transmission.reel_ratio
        self.inertia = params.transmission.drive_inertia
        self.l1 = params.spine.aes_length

    # -- the equations --------------------------------------------------------------------------
    def _drive(self, q1: np.ndarray, w1: np.ndarray, acc: Any) -> Drive:
        zero = np.zeros_like(q1)
        return Drive(None, 2.0 * q1, 2.0 * w1, q1, w1, acc + zero, self.l1 + zero,  # type: ignore[arg-type]
                     zero, zero, zero)

    def command(self, phase: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """β_c = g φD [rad], φ̇D [rad/s], φ̈D [rad/s²] at motor angles ``phase`` (M1–M2)."""
        angle, d1, d2 = reel_from_motor_angle(phase, self.a)
        return self.g * np.asarray(angle), omega * np.asarray(d1), omega * omega * np.asarray(d2)

    def accelerations(self, b: Batch, beta_c: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q̈1, q̈2 [rad/s²] at state x = (q1, q̇1, q2, q̇2), shape (4, E), and commanded bend β_c (W1, M7).

        τJ1 and q̈2 are affine in q̈1 (M7 solved for q̈2, then M8), so two evaluations give (W1)'s q̈1.
        """
        q1, w1, q2, w2 = x
        l0 = tail_loads(self.tc, b.pes_stiffness, self._drive(q1, w1, 0.0), q2, w2)
        l1 = tail_loads(self.tc, b.pes_stiffness, self._drive(q1, w1, 1.0), q2, w2)
        t0 = np.asarray(l0.joint_torque)
        slope = np.asarray(l1.joint_torque) - t0
        moment = self.kw * (beta_c - 2.0 * q1) - b.aes_stiffness * 2.0 * q1      # (W1): = c_J τJ1
        acc1 = (moment / self.cj - t0) / slope
        acc2 = np.asarray(l0.q2_acc) + acc1 * (np.asarray(l1.q2_acc) - np.asarray(l0.q2_acc))
        return acc1, acc2

    def _rate(self, b: Batch, phase: np.ndarray, x: np.ndarray) -> np.ndarray:
        acc1, acc2 = self.accelerations(b, self.command(phase, b.omega)[0], x)
        return np.stack([x[1], acc1, x[3], acc2])

    def steps_per_cycle(self, b: Batch) -> int:
        """N (even): the fin's step rule, ≥ 256 steps, and ω_w h ≤ WIRE_STEP_LIMIT for the wire mode."""
        n_fin = int(np.max(steps_per_cycle_each(self.params, b.frequency_hz, b.pes_stiffness)))
        # The driven row's inertia, with the fin free: M11 − M12²/M22 at q2 = 0 (M7–M8).
        tc = self.tc
        m11 = tc.link1_inertia_o + tc.fin_inertia_o2 + tc.fin_mass * (self.l1**2 + 2.0 * self.l1 * tc.fin_com)
        m12 = tc.fin_inertia_o2 + tc.fin_mass * self.l1 * tc.fin_com
        inertia = m11 - m12 * m12 / tc.fin_inertia_o2
        omega_w = np.sqrt(2.0 * (self.kw + b.aes_stiffness) / (self.cj * inertia))
        n_wire = int(np.max(np.ceil(omega_w / (WIRE_STEP_LIMIT * b.frequency_hz))))
        fin_h = float(np.min(max_fin_step(tc, b.pes_stiffness) * b.frequency_hz))
        n = max(n_fin, n_wire, math.ceil(1.0 / fin_h), 256)
        return n + n % 2

    def integrate(self, b: Batch, x0: np.ndarray, n_steps: int, steps_per_cycle: int,
                  record: bool = False) -> tuple[np.ndarray, list[np.ndarray]]:
        """RK4 over ``n_steps`` steps of 2π/N in motor angle from φm = 0; states (4, E)."""
        dphi = 2.0 * math.pi / steps_per_cycle
        h = dphi / b.omega
        x = x0.copy()
        out = [x] if record else []
        for j in range(n_steps):
            p0 = np.full_like(h, j * dphi)
            k1 = self._rate(b, p0, x)
            k2 = self._rate(b, p0 + 0.5 * dphi, x + 0.5 * h * k1)
            k3 = self._rate(b, p0 + 0.5 * dphi, x + 0.5 * h * k2)
            k4 = self._rate(b, p0 + dphi, x + h * k3)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if record:
                out.append(x)
        return x, out

    def rest_state(self, b: Batch) -> np.ndarray:
        """At φm = 0: β = β_c = 0, the AES moving as commanded, the fin at rest relative to it."""
        _, rate, _ = self.command(np.zeros_like(b.omega), b.omega)
        zero = np.zeros_like(b.omega)
        return np.stack([zero, 0.5 * self.g * rate, zero, zero])

    def steady(self, b: Batch, x0: np.ndarray | None = None, *, tol: float = 1e-10,
               max_iter: int = 30) -> Cycle:
        """The periodic steady state by Newton shooting on x(T/2) + x(0) = 0 (odd symmetry, §3).

        Each Newton step is shortened to at most STEP_LIMIT in the scaled state (angles, rates/ω).
        """
        n = self.steps_per_cycle(b)
        e = b.omega.size
        x = self.rest_state(b) if x0 is None else x0.copy()
        scale = np.array([1.0, 1.0, 1.0, 1.0])[:, None] * np.ones((1, e))
        scale[1] *= b.omega
        scale[3] *= b.omega
        big = Batch(*(np.tile(v, 5) for v in (b.frequency_hz, b.pes_stiffness, b.aes_stiffness)))
        res = np.full(e, np.inf)
        for _ in range(max_iter):
            eps = 1e-7 * scale
            xs = np.concatenate([x] + [x + np.eye(4)[k][:, None] * eps for k in range(4)], axis=1)
            end, _ = self.integrate(big, xs, n // 2, n)
            f_all = (end + xs) / np.tile(scale, 5)
            f0 = f_all[:, :e]
            res = np.max(np.abs(f0), axis=0)
            if np.all(res < tol):
                break
            jac = np.stack([(f_all[:, (k + 1) * e:(k + 2) * e] - f0) / 1e-7 for k in range(4)], axis=1)  # (4,4,E)
            step = np.linalg.solve(np.moveaxis(jac, -1, 0), -f0.T[:, :, None])[:, :, 0].T
            step = np.where(res < tol, 0.0, step)
            step /= np.maximum(1.0, np.max(np.abs(step), axis=0) / STEP_LIMIT)
            x = x + step * scale
        if not np.all(res < 1e-7):
            raise RuntimeError(f"no steady state: residual {float(np.max(res)):.2e}")
        return self.cycle(b, x, n, res)

    def cycle(self, b: Batch, x0: np.ndarray, n: int, residual: np.ndarray) -> Cycle:
        """Record one cycle from x0 and evaluate (W2), the loads and the energy flows."""
        _, states = self.integrate(b, x0, n - 1, n, record=True)
        phase = np.arange(n) * (2.0 * math.pi / n)
        xs = np.stack(states, axis=-1)                                       # (4, E, N)
        pb = Batch(*(np.repeat(v, n) for v in (b.frequency_hz, b.pes_stiffness, b.aes_stiffness)))
        ph = np.tile(phase, b.omega.size)
        flat = xs.reshape(4, -1)
        beta_c, rate, acc = self.command(ph, pb.omega)
        acc1, _ = self.accelerations(pb, beta_c, flat)
        loads = tail_loads(self.tc, pb.pes_stiffness, self._drive(flat[0], flat[1], acc1), flat[2], flat[3])
        wire = self.kw * (beta_c - 2.0 * flat[0])
        power = (self.g * wire + self.sj * self.inertia * acc) * rate       # (W2)
        q2, w_fin = flat[2], flat[1] + flat[3]
        v_t = self.l1 * flat[1] * np.sin(q2)
        v_lat = self.l1 * flat[1] * np.cos(q2) + self.tc.trailing_edge * w_fin
        reactive = -self.tc.half_te_added_mass * v_lat * v_lat * v_t
        shape = (b.omega.size, n)
        def r(v: Any) -> np.ndarray:
            return np.asarray(v).reshape(shape)
        return Cycle(phase=phase, theta1=r(flat[0]), theta2=r(flat[0] + flat[2]), beta=r(2.0 * flat[0]),
                     power=r(power), joint_torque=r(loads.joint_torque), thrust=r(loads.force_x),
                     fin_axial_force=r(loads.fin_axial_force), drag_power=r(loads.drag_power),
                     reactive_power=r(reactive),
                     wire_power=r(wire * 2.0 * flat[1]), residual=residual, start=x0)

    def from_rest(self, b: Batch, duration_s: float) -> dict[str, np.ndarray]:
        """Half peak-to-peak of θ1, θ2, θs over ``duration_s`` from rest (the targets' amplitudes)."""
        out: dict[str, list[float]] = {"theta1": [], "theta2": [], "theta_s": []}
        for i in range(b.omega.size):
            one = b.take(np.array([i]))
            n = self.steps_per_cycle(one)
            steps = math.floor(duration_s * float(one.frequency_hz[0]) * n + 1e-9)
            _, states = self.integrate(one, self.rest_state(one), steps, n, record=True)
            xs = np.stack(states, axis=-1)[:, 0, :]
            th1, th2 = xs[0], xs[0] + xs[2]
            out["theta1"].append(0.5 * float(np.ptp(th1)))
            out["theta2"].append(0.5 * float(np.ptp(th2)))
            out["theta_s"].append(0.5 * float(np.ptp(xs[2] - xs[0])))
        return {k: np.array(v) for k, v in out.items()}

    def aes_stiffness_max(self) -> float:
        """M17 with the wire in series: κ1 K_w/(K_w + κ1) = κ1_max,rigid (∞ when K_w ≤ it) [N m]."""
        k = aes_stiffness_max(self.params)
        return math.inf if self.kw <= k else k * self.kw / (self.kw - k)

    def aes_stiffness_min(self, cycle: Cycle) -> np.ndarray:
        """M18 from the peak |fin axial force| of the cycle [N m]."""
        return np.asarray(aes_stiffness_min(self.params, np.max(np.abs(cycle.fin_axial_force), axis=-1)))
