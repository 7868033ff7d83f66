"""Real command streams through the live path give the offline steady state.

A controller's commands are noisy samples of a smooth drive: stamps jitter around the tick the
values belong to, messages drop, repeat and burst, rates vary, fields vary. Each stream goes
through what the nodes run (DriveTrack + TailIntegrator → MotorFromTail → PowerWindow) and
its windows of whole cycles must give the offline steady state at 6 Hz, 0.8 mm PES, 0.4 mm
AES: mean and variance of P_m within 2 %, κ1* within 1 % (issue 11's tolerances).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from fish_twin.live.command import Command, CommandRejected, DriveTrack
from fish_twin.live.motor_from_tail import MotorFromTail
from fish_twin.live.power_window import PowerStats, PowerWindow
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.kinematics import reel_from_motor
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import VarianceQuadratic, aes_stiffness, pes_stiffness

from ..nodes.telemetry.recorded_runs import RATE_HZ, hog_runs

F_HZ = 6.0
T0 = 1234.5          # stamps are epoch-like, far from zero


def tick_stream(params: FishParams, rate_hz: float, seconds: float, *, fields: str = "both",
                stamp_error: Callable[[np.random.Generator], float] = lambda rng: 0.0, seed: int = 1,
                frequency: Callable[[float], float] = lambda t: F_HZ) -> Iterator[Command]:
    """Commands on the controller's tick schedule (values exact at the tick), stamped with an error."""
    rng = np.random.default_rng(seed)
    a, phi = params.transmission.eccentric_ratio, 0.0
    for k in range(int(rate_hz * seconds)):
        t = k / rate_hz
        w = 2 * math.pi * frequency(t)
        if k:
            phi += 0.5 * (w + 2 * math.pi * frequency(t - 1 / rate_hz)) / rate_hz
        stamp = T0 + t + stamp_error(rng)
        angle = phi % (2 * math.pi)
        reel = reel_from_motor(angle, w, a)
        yield {"both": Command(stamp, motor_angle=angle, motor_speed=w),
               "angle": Command(stamp, motor_angle=angle),
               "speed": Command(stamp, motor_speed=w),
               "reel": Command(stamp, reel_angle=float(reel.angle), reel_rate=float(reel.rate)),
               "reel_angle": Command(stamp, reel_angle=float(reel.angle))}[fields]


def uniform(half_width_s: float) -> Callable[[np.random.Generator], float]:
    return lambda rng: half_width_s * (2 * rng.random() - 1)


def live_windows(params: FishParams, stream: Iterator[Command], skip_s: float,
                 fill_s: float = 0.0) -> tuple[list[PowerStats], int]:
    """The windows of whole cycles the nodes would publish, after ``skip_s`` [s]; and the refusals.

    ``fill_s``: the stream period tail_dynamics fills holes with (0: not filled).
    """
    k2 = float(pes_stiffness(params, 0.8e-3))
    k1 = float(aes_stiffness(params, 0.4e-3))
    integ, motor = TailIntegrator(params, k2), MotorFromTail(params)
    window = PowerWindow(6, aes_stiffness=k1, pes_stiffness=k2)
    out, refused = [], 0
    for cmd in stream:
        try:
            samples = integ.push_filled(cmd, fill_s)
        except CommandRejected:
            refused += 1
            continue
        for sample in samples:
            ld = sample.loads
            m = motor.sample(sample.stamp_s, float(ld.theta1), float(ld.theta1_rate), float(ld.joint_torque), k1)
            stats = window.add(sample.stamp_s, m.phase, m.a, m.b, m.power, m.omega)
            if stats is not None and stats.window_start_s >= T0 + skip_s:
                out.append(stats)
    return out, refused


def pooled(windows: list[PowerStats]) -> PowerStats:
    """The windows' moments averaged (what a longer window would give)."""
    def mean(field: str) -> float:
        return float(np.mean([getattr(w, field) for w in windows]))
    p, a = mean("power_mean"), mean("a_mean")
    return dataclasses.replace(
        windows[-1], power_mean=p, a_mean=a, frequency_hz=mean("frequency_hz"), b_var=mean("b_var"),
        power_var=float(np.mean([w.power_var + w.power_mean**2 for w in windows])) - p * p,
        ab_cov=mean("ab_cov"))


def offline_figures(params: FishParams) -> tuple[float, float, float]:
    """(mean P_m [W], var P_m [W²], κ1* unclipped [N m]) of the steady state at 6 Hz, 0.8 mm PES, 0.4 mm AES."""
    k2 = float(pes_stiffness(params, 0.8e-3))
    k1 = float(aes_stiffness(params, 0.4e-3))
    a, b = periodic_steady_state(params, F_HZ, k2).power_split()
    quad = VarianceQuadratic.from_samples(a[0], b[0])
    return float((a[0] + k1 * b[0]).mean()), float(quad.variance(k1)), float(quad.unconstrained_optimum)


def assert_matches_offline(params: FishParams, windows: list[PowerStats], *, tol: float = 0.02,
                           kappa_tol: float = 0.01) -> None:
    assert len(windows) >= 2
    mean, var, kappa = offline_figures(params)
    for w in windows:
        assert w.frequency_hz == pytest.approx(F_HZ, rel=tol)
        assert w.power_mean == pytest.approx(mean, rel=tol)
        assert w.power_var == pytest.approx(var, rel=tol)
        assert -w.ab_cov / w.b_var == pytest.approx(kappa, rel=kappa_tol)


@pytest.mark.parametrize(("rate_hz", "half_width_s", "fields"), [
    (1000.0, 0.3e-3, "both"), (100.0, 3e-3, "both"), (1000.0, 0.3e-3, "angle"), (100.0, 3e-3, "angle"),
    (1000.0, 0.3e-3, "reel"), (1000.0, 0.3e-3, "reel_angle"), (1000.0, 0.3e-3, "speed"), (200.0, 1e-3, "both")])
def test_jittered_stamps_give_the_steady_state(params: FishParams, rate_hz: float, half_width_s: float,
                                               fields: str) -> None:
    # Uniform stamp jitter of ±0.3 ms at 1 kHz (±30 % of the period), ±3 ms at 100 Hz. At 100 Hz
    # a 6 Hz cycle holds ~16 power samples at uneven times, whose higher harmonics no quadrature
    # resolves: one 6-cycle window's variance scatters by ±2 % (test_uneven_sampling_scatter), so
    # there the run's windows are pooled (a longer window_cycles does the same live).
    windows, refused = live_windows(params, tick_stream(params, rate_hz, 8.0, fields=fields,
                                                        stamp_error=uniform(half_width_s)), skip_s=2.0)
    assert refused == 0
    assert_matches_offline(params, windows if rate_hz >= 1000 else [pooled(windows)] * 2)


def test_publish_time_stamps_with_load_spikes(params: FishParams) -> None:
    # Stamped at publish time under load: mostly 0.05-0.3 ms late, 2 % of them up to 5 ms late
    # (then out of order and refused; the stream goes on).
    def late(rng: np.random.Generator) -> float:
        return float(rng.exponential(1.5e-4) + (rng.uniform(0, 5e-3) if rng.random() < 0.02 else 0.0))
    windows, refused = live_windows(params, tick_stream(params, 1000.0, 8.0, stamp_error=late), skip_s=2.0)
    assert 0 < refused < 800
    assert_matches_offline(params, windows)


@pytest.mark.parametrize("rate_hz", [50.0, 100.0, 1000.0])
def test_clean_streams_at_any_rate(params: FishParams, rate_hz: float) -> None:
    # At 50 Hz a 6 Hz cycle has only 8 samples, so the trapezoidal windows themselves are ~2 % off.
    windows, _ = live_windows(params, tick_stream(params, rate_hz, 10.0), skip_s=2.0)
    tol = 0.03 if rate_hz < 100 else 1e-4
    assert_matches_offline(params, windows, tol=tol, kappa_tol=tol)


def test_drops_duplicates_and_a_frequency_step(params: FishParams) -> None:
    # 5 % dropped, 1 % sent twice, ±0.3 ms jitter, and a 4 → 6 Hz step at t = 4 s: the windows
    # that start a second after the step (the tail's own transient) give the 6 Hz steady state.
    rng = np.random.default_rng(7)

    def degraded() -> Iterator[Command]:
        for cmd in tick_stream(params, 1000.0, 12.0, stamp_error=uniform(0.3e-3),
                               frequency=lambda t: 4.0 if t < 4.0 else 6.0):
            u = rng.random()
            if u < 0.05:
                continue
            yield cmd
            if u > 0.99:
                yield cmd
    windows, refused = live_windows(params, degraded(), skip_s=5.0)
    assert 0 < refused < 200                          # the duplicates
    assert_matches_offline(params, windows)


def test_a_frequency_ramp_is_followed(params: FishParams) -> None:
    # 4 → 6 Hz over 2 s (constant acceleration: inside the estimator's model), position only.
    windows, _ = live_windows(params, tick_stream(params, 1000.0, 10.0, fields="angle",
                                                  stamp_error=uniform(0.3e-3),
                                                  frequency=lambda t: float(np.clip(4.0 + (t - 2.0), 4.0, 6.0))),
                              skip_s=5.0)
    assert_matches_offline(params, windows)


def test_unsynchronised_clock_and_controller_restart(params: FishParams) -> None:
    # Stamps 7 s behind (another clock) change nothing; a controller restart (stamps jump back
    # to its own zero) restarts the tail from rest, and the windows after it are right again.
    def restarted() -> Iterator[Command]:
        for cmd in tick_stream(params, 1000.0, 5.0, stamp_error=uniform(0.3e-3)):
            yield Command(cmd.stamp_s - 7.0, cmd.motor_angle, cmd.motor_speed)
        for cmd in tick_stream(params, 1000.0, 6.0, stamp_error=uniform(0.3e-3), seed=2):
            yield Command(cmd.stamp_s - T0 + 100.0, cmd.motor_angle, cmd.motor_speed)
    k2 = float(pes_stiffness(params, 0.8e-3))
    integ = TailIntegrator(params, k2)
    started = [s.stamp_s for c in restarted() if (s := integ.push(c)) is not None and s.restarted]
    assert len(started) == 2 and integ.track.restarts == 1
    windows, _ = live_windows(params, (c for c in restarted() if c.stamp_s < 1000.0 and c.stamp_s > 102.0),
                              skip_s=-T0 + 103.0)
    assert_matches_offline(params, windows)


def test_uneven_sampling_scatter(params: FishParams) -> None:
    # The limit above is the sampling, not the drive estimate: power samples exact at uneven times
    # (values taken at the jittered stamps) scatter one window's variance just as much, while the
    # cubic windows are exact on an even 100 Hz grid.
    w = 2 * math.pi * F_HZ

    def consistent(half_width_s: float) -> Iterator[Command]:
        rng = np.random.default_rng(1)
        for k in range(1000):
            t = k / 100.0 + half_width_s * (2 * rng.random() - 1)
            yield Command(T0 + t, motor_angle=(w * t) % (2 * math.pi), motor_speed=w)
    even, _ = live_windows(params, consistent(0.0), skip_s=2.0)
    uneven, _ = live_windows(params, consistent(3e-3), skip_s=2.0)
    spread = [u.power_var / even[0].power_var - 1 for u in uneven]
    _, var, _ = offline_figures(params)
    assert max(abs(e.power_var / var - 1) for e in even) < 1e-4      # trapezoids: -3.3e-3
    assert 0.005 < max(abs(s) for s in spread) < 0.04
    assert abs(pooled(uneven).power_var / even[0].power_var - 1) < 0.01


def stalling(params: FishParams, stall_s: float, every_s: float, seed: int, rate_hz: float = 1000.0,
             seconds: float = 10.0, burst_step_s: float = 2e-6) -> Iterator[Command]:
    """Stamped at publish time: every ``every_s`` the controller's loop stalls for ``stall_s``, then
    sends the ticks it owes back to back (their stamps all ~the stall's end, ``burst_step_s`` apart,
    their angles and speed on schedule); otherwise 50 µs late on average."""
    rng = np.random.default_rng(seed)
    period = 1.0 / rate_hz
    stall_start, owed_until = -1.0, -1.0
    for cmd in tick_stream(params, rate_hz, seconds):
        t = cmd.stamp_s - T0
        if t % every_s < period and t > 1.0:
            stall_start, owed_until = t, t + stall_s
        if t < owed_until:
            stamp = T0 + owed_until + burst_step_s / period * (t - stall_start)
        else:
            stamp = cmd.stamp_s + float(rng.exponential(5e-5))
        yield Command(stamp, cmd.motor_angle, cmd.motor_speed)


@pytest.mark.parametrize("stall_s", [0.02, 0.06])
def test_a_stalled_publisher_sending_its_backlog(params: FishParams, stall_s: float) -> None:
    # Every 1.3 s: the rates still agree with the estimate, so the angles' offsets are late
    # stamps, not a change of speed: the windows stay the steady state's.
    windows, refused = live_windows(params, stalling(params, stall_s, 1.3, seed=5), skip_s=2.0)
    assert refused < 50
    assert_matches_offline(params, windows)


@pytest.mark.parametrize(("stall_s", "rate_hz"), [(0.04, 1000.0), (0.15, 500.0)])
def test_holes_in_every_window_are_filled_with_the_motion_integrated(params: FishParams, stall_s: float,
                                                                     rate_hz: float) -> None:
    # A loop that stalls every 0.45 s, more often than a 6-cycle window (1 s) lasts, as a
    # controller beside a CPU hog does: every window holds a hole in the stamps, which drops it.
    # Filled with the states the tail passed through (one per period), the windows come back,
    # and they are the steady state's.
    def stream() -> Iterator[Command]:
        return stalling(params, stall_s, 0.45, seed=7, rate_hz=rate_hz, burst_step_s=5e-5)
    holed, _ = live_windows(params, stream(), skip_s=2.0)
    assert holed == []
    windows, refused = live_windows(params, stream(), skip_s=2.0, fill_s=1.0 / rate_hz)
    assert refused < 50
    assert len(windows) >= 6
    assert_matches_offline(params, windows)


def test_the_filled_states_are_those_of_the_unbroken_stream(params: FishParams) -> None:
    # 100 ms of a clean 1 kHz stream missing: the states filled in at the missing ticks are the
    # ones the whole stream gives there (constant speed: the extrapolated drive is the drive).
    k2 = float(pes_stiffness(params, 0.8e-3))
    whole, holed = TailIntegrator(params, k2), TailIntegrator(params, k2)
    at: dict[int, tuple[float, float]] = {}
    filled: list[tuple[int, float, float]] = []
    for k, cmd in enumerate(tick_stream(params, 1000.0, 3.0)):
        s = whole.push(cmd)
        assert s is not None
        at[k] = (float(s.loads.theta_s), float(s.loads.theta_s_rate))
        if 2000 < k < 2100:
            continue
        samples = holed.push_filled(cmd, 1e-3)
        assert len(samples) == (100 if k == 2100 else 1)
        filled += [(round((x.stamp_s - T0) * 1000), float(x.loads.theta_s), float(x.loads.theta_s_rate))
                   for x in samples[:-1]]
    assert [k for k, _, _ in filled] == list(range(2001, 2100))
    amplitude = max(abs(a) for a, _ in at.values())
    rate_amplitude = max(abs(r) for _, r in at.values())
    assert max(abs(a - at[k][0]) for k, a, _ in filled) < 1e-3 * amplitude
    assert max(abs(r - at[k][1]) for k, _, r in filled) < 1e-3 * rate_amplitude
    # Shorter than FILL_AFTER periods: nothing filled.
    short = TailIntegrator(params, k2)
    counts = [len(short.push_filled(cmd, 1e-3)) for k, cmd in enumerate(tick_stream(params, 1000.0, 1.0))
              if not 500 < k < 504]
    assert counts.count(1) == len(counts)


def recorded(stamps: np.ndarray) -> Iterator[Command]:
    """A recorded controller's commands: its stamps [s, from 0], tick k's exact φm and ω."""
    w = 2 * math.pi * F_HZ
    for k, t in enumerate(stamps):
        yield Command(T0 + float(t), motor_angle=(w * k / RATE_HZ) % (2 * math.pi), motor_speed=w)


def phase_offsets(params: FishParams, stamps: np.ndarray) -> np.ndarray:
    """How far [rad] the estimated drive is from the commands at each stamp where the loop was on
    its schedule (from 1 s on, the median lag over its last 512 sends under 4 ms).

    Command k holds the values of its tick τ_k = s0 + k / RATE_HZ (s0: the least stamp − k / RATE_HZ)
    and is stamped ℓ_k ≥ 0 after it. A drive on the commands is φ(t) = ω (t − s0 − L), with L the
    stream's typical lag; the offset is ω times the distance of the L the estimate implies at each
    stamp from the lags' [5th percentile, median]."""
    w = 2 * math.pi * F_HZ
    lag = stamps - np.arange(stamps.size) / RATE_HZ
    s0 = float(lag.min())
    lag -= s0
    track, implied = DriveTrack(params), []
    for cmd in recorded(stamps):
        track.push(cmd)
        behind = w * (cmd.stamp_s - T0 - s0) - track.estimator.estimate().angle
        implied.append(((behind + math.pi) % (2 * math.pi) - math.pi) / w)
    on_time = np.array([k >= RATE_HZ and np.median(lag[max(k - 511, 0):k + 1]) < 4e-3
                        for k in range(stamps.size)])
    lo, hi = np.percentile(lag[on_time], [5, 50])
    est = np.asarray(implied)[on_time]
    return w * np.maximum(np.maximum(lo - est, est - hi), 0.0)


@pytest.mark.parametrize("run", sorted(hog_runs()))
def test_recorded_controller_streams_give_the_steady_state_and_the_commanded_phase(params: FishParams,
                                                                                   run: str) -> None:
    # test_real_controller's 500 Hz controller beside its CPU hog, stamped at publish time: 0-20 ms
    # late, bursts of backlog, some runs up to 1.4 s behind. Every window from 1 s on is the steady
    # state's, and where the loop is on its schedule the drive's phase is the commands'. Before the
    # rates were fused ahead of the angles, late_after_start's second stamp (2.8 ms late) set α to
    # −18.6 rad/s²: the drive ended 2.8 rad off the commands, and a burst at 7.1 s moved it by 0.8 rad
    # (windows 5 % off in mean power: a failure of test_real_controller); run0 was 0.35 rad off.
    stamps = hog_runs()[run]
    windows, refused = live_windows(params, recorded(stamps), skip_s=1.0, fill_s=1.0 / RATE_HZ)
    assert refused == 0
    assert len(windows) >= 6
    assert_matches_offline(params, windows, tol=0.005, kappa_tol=0.005)
    offsets = phase_offsets(params, stamps)
    assert np.percentile(offsets, 99) < 0.01, (np.median(offsets), np.percentile(offsets, 99), offsets.max())
