"""A mission profile run offline through the live layer: the graph's numbers without the graph.

Commands on the commander's grid (φm from the profile's exact phase integral, ω = 2π f(t))
drive the same :class:`TailIntegrator`, :class:`MotorFromTail` and :class:`PowerWindow` the
nodes use. κ1 never changes the motion (MODEL.md §5), so one run gives A(t) and B(t), and the
motor power of any AES is P = A + κ1(t)·B (M12):

- scheduled: κ1(t) the setpoints of a :class:`StiffnessScheduler` fed with the commands,
  each applied from the sample after its command (as motor_power does on receiving it);
- fixed: the one κ1 that minimises the duration-weighted cycle variance over the profile's
  windows, −Σ d·cov(A, B) / Σ d·var(B) (M14 over the mission), within the bounds.

:func:`profile_metrics` is the one definition of energy, peak power and power variance, applied
alike to the offline series and to a recording of the live graph. Windows begin at the first
motor-phase wrap after their series starts (or after a hole): a live graph whose motor_power
saw its first tail state a cycle later than the commander's first command has every window a
cycle later, and over a profile whose frequency steps that alone moves the power variance
(a CI run: 16 %, with energy and peak power equal). To compare like with like, run the offline
profile with ``align_to`` = :func:`fresh_window_starts` of the recording.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fish_twin.live.command import Command
from fish_twin.live.motor_from_tail import MotorFromTail
from fish_twin.live.power_window import PowerStats, PowerWindow
from fish_twin.live.stiffness_schedule import StiffnessScheduler
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.kinematics import reel_from_motor
from fish_twin.model.mission_profile import FrequencyProfile
from fish_twin.model.params import FishParams

__all__ = ["ProfileMetrics", "ProfileRun", "best_fixed_stiffness", "profile_metrics", "run_profile"]


@dataclass(frozen=True)
class ProfileMetrics:
    """Over a span of a profile: energy [J], mean and peak power [W], power variance [W²].

    The variance is the duration-weighted mean of the windows' cycle variances (what the AES
    reduces; the drift of mean power between frequencies is not in it).
    """

    energy_j: float
    mean_power_w: float
    peak_power_w: float
    power_var_w2: float
    duration_s: float
    windows: int

    def relative_difference(self, other: ProfileMetrics) -> dict[str, float]:
        """|self − other| / |other| per metric."""
        return {name: abs(getattr(self, name) - getattr(other, name)) / max(abs(getattr(other, name)), 1e-300)
                for name in ("energy_j", "peak_power_w", "power_var_w2")}


_START_TOLERANCE_S = 1e-6
"""A recorded window's start is epoch seconds in a float64 (ulp 2.4e-7 s in 2026): a CI run's
window at 4 s came back as 3.99999976 s from the profile's start, fell outside a 1e-9 margin, and
the live span had 7 windows to the offline run's 8 (its variance 18 % off)."""


def _inside(windows: Sequence[PowerStats], start_s: float, end_s: float) -> list[PowerStats]:
    return [w for w in windows if w.window_start_s >= start_s - _START_TOLERANCE_S
            and w.window_start_s + w.window_duration_s <= end_s + _START_TOLERANCE_S]


def profile_metrics(t: np.ndarray, power: np.ndarray, windows: Sequence[PowerStats], *,
                    start_s: float, end_s: float) -> ProfileMetrics:
    """Energy ∫P dt (trapezoid), peak and variance of a power series over [start_s, end_s] [s].

    Energy and peak over the samples inside the span; the variance over the windows wholly inside
    it (times on one clock: the profile's, from its first command).
    """
    keep = (t >= start_s) & (t <= end_s)
    tk, pk = t[keep], power[keep]
    if tk.size < 2:
        raise ValueError(f"no power samples between {start_s:g} s and {end_s:g} s")
    energy = float(np.sum(0.5 * (pk[1:] + pk[:-1]) * np.diff(tk)))
    inside = _inside(windows, start_s, end_s)
    d = np.asarray([w.window_duration_s for w in inside])
    var = float(np.sum(d * np.asarray([w.power_var for w in inside])) / np.sum(d)) if inside else math.nan
    span = float(tk[-1] - tk[0])
    return ProfileMetrics(energy, energy / span, float(np.max(pk)), var, span, len(inside))


def best_fixed_stiffness(windows: Sequence[PowerStats], lower: float = 0.0, upper: float = math.inf) -> float:
    """κ1 [N m] minimising Σ d·var(A + κ1 B) over the windows (M13–M14), clamped to [lower, upper]."""
    d = np.asarray([w.window_duration_s for w in windows])
    cov = float(np.sum(d * np.asarray([w.ab_cov for w in windows])))
    var_b = float(np.sum(d * np.asarray([w.b_var for w in windows])))
    if not var_b > 0:
        raise ValueError("no window with var(B) > 0: the AES stiffness does not change the power")
    return min(max(-cov / var_b, lower), upper)


@dataclass(frozen=True)
class ProfileRun:
    """One offline run: per-sample series (t [s], A [W], B [rad²/s], ω [rad/s], κ1(t) [N m])."""

    t: np.ndarray
    a: np.ndarray
    b: np.ndarray
    omega: np.ndarray
    aes_stiffness: np.ndarray
    windows: list[PowerStats]             # of the scheduled power (A, B statistics are κ1-free)
    setpoints: list[tuple[float, float]]  # (stamp [s], κ1 [N m]) as published

    @property
    def power(self) -> np.ndarray:
        """P_m [W] of the scheduled AES (M12)."""
        return np.asarray(self.a + self.aes_stiffness * self.b)

    def fixed_power(self, aes_stiffness: float) -> np.ndarray:
        """P_m [W] of a fixed AES κ1 [N m]."""
        return np.asarray(self.a + aes_stiffness * self.b)

    def fixed_metrics(self, aes_stiffness: float, *, start_s: float, end_s: float) -> ProfileMetrics:
        """The metrics of a fixed κ1 [N m] over [start_s, end_s] (variance exact from the windows)."""
        base = profile_metrics(self.t, self.fixed_power(aes_stiffness), [], start_s=start_s, end_s=end_s)
        inside = _inside(self.windows, start_s, end_s)
        d = np.asarray([w.window_duration_s for w in inside])
        k = aes_stiffness
        v = np.asarray([w.a_var + 2.0 * k * w.ab_cov + k * k * w.b_var for w in inside])
        var = float(np.sum(d * v) / np.sum(d)) if inside else math.nan
        return ProfileMetrics(base.energy_j, base.mean_power_w, base.peak_power_w, var, base.duration_s, len(inside))

    def scheduled_metrics(self, *, start_s: float, end_s: float) -> ProfileMetrics:
        """The metrics of the scheduled AES over [start_s, end_s]."""
        return profile_metrics(self.t, self.power, self.windows, start_s=start_s, end_s=end_s)


def fresh_window_starts(windows: Sequence[PowerStats], tolerance_s: float = 1e-3) -> list[float]:
    """Start times [s] of the windows that do not follow on from the one before.

    The first, and any after a hole: where a run aligned with them must begin its windows.
    """
    starts: list[float] = []
    end: float | None = None
    for w in sorted(windows, key=lambda x: x.window_start_s):
        if end is None or abs(w.window_start_s - end) > tolerance_s:
            starts.append(w.window_start_s)
        end = w.window_start_s + w.window_duration_s
    return starts


def run_profile(params: FishParams, profile: FrequencyProfile, *, pes_stiffness: float,
                scheduler: StiffnessScheduler | None, aes_stiffness: float = 0.0, rate_hz: float = 1000.0,
                window_cycles: int = 6, duration_s: float | None = None,
                align_to: Sequence[float] = (), replay: Sequence[tuple[float, float]] | None = None) -> ProfileRun:
    """Run ``profile`` through the live layer, as the graph would.

    Commands at ``rate_hz`` [Hz] from t = 0 (as the commander) for ``duration_s`` [s] (default
    the profile's); κ1 from ``scheduler`` or fixed at ``aes_stiffness`` [N m]. Windows begin at
    the first wrap, and again at each wrap of ``align_to`` [s] (a recording's window starts):
    half a cycle before each, the open window is dropped.

    ``replay``: (t [s], κ1 [N m]) pairs, each κ1 in force from the first sample at or after its
    t — the times a recording's motor_power installed its setpoints
    (:attr:`fish_twin.bag.profile.RecordedProfile.applied`). κ1 then follows them, from the
    scheduler's (or ``aes_stiffness``'s) start value; the scheduler's own setpoints are still
    listed in ``setpoints``.
    """
    duration = profile.duration_s if duration_s is None else duration_s
    integrator = TailIntegrator(params, pes_stiffness)
    motor = MotorFromTail(params)
    kappa = scheduler.follower.value if scheduler is not None else aes_stiffness
    window = PowerWindow(window_cycles, aes_stiffness=kappa, pes_stiffness=pes_stiffness)
    a = params.transmission.eccentric_ratio
    n = round(duration * rate_hz)
    rows = np.empty((n + 1, 5))
    count = 0
    windows: list[PowerStats] = []
    setpoints: list[tuple[float, float]] = []
    resets = sorted(t0 - 0.5 / max(profile.frequency_at(t0), 1e-9) for t0 in align_to)
    replayed = sorted(replay, key=lambda p: p[0]) if replay is not None else None
    r = 0
    for k in range(n + 1):
        t = k / rate_hz
        while resets and t >= resets[0]:
            resets.pop(0)
            window.reset()
        if replayed is not None:
            while r < len(replayed) and t >= replayed[r][0] - 1e-9:
                kappa = window.aes_stiffness = replayed[r][1]
                r += 1
        phi = profile.phase_at(t)
        omega = 2.0 * math.pi * profile.frequency_at(t)
        phi %= 2.0 * math.pi
        reel = reel_from_motor(phi, omega, a)
        # what the commander sends (joints both): the drive estimate fuses all four
        sample = integrator.push(Command(t, motor_angle=phi, motor_speed=omega, reel_angle=float(reel.angle),
                                         reel_rate=float(reel.rate)))
        if sample is None:
            continue
        ld = sample.loads
        s = motor.sample(t, float(ld.theta1), float(ld.theta1_rate), float(ld.joint_torque), kappa)
        rows[count] = (t, s.a, s.b, s.omega, kappa)
        count += 1
        stats = window.add(t, s.phase, s.a, s.b, s.power, s.omega)
        if stats is not None:
            windows.append(stats)
        if scheduler is not None:
            new = scheduler.on_command(t, motor_speed=omega)
            if new is not None:
                if replayed is None:
                    kappa = window.aes_stiffness = new
                setpoints.append((t, new))
    out = rows[:count]
    return ProfileRun(out[:, 0].copy(), out[:, 1].copy(), out[:, 2].copy(), out[:, 3].copy(), out[:, 4].copy(),
                      windows, setpoints)
