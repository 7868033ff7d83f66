"""The drive estimator (φm, ω, α): exact on clean streams, learns the jitter, stays well posed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.live.command import Command, DriveTrack
from fish_twin.live.drive_estimator import DriveEstimator
from fish_twin.model.params import FishParams

OMEGA = 2 * math.pi * 6.0


def test_clean_stream_is_followed_exactly_and_the_covariance_stays_positive() -> None:
    # Very precise measurements (a tight start, exact values) once made the covariance indefinite
    # by rounding (sqrt of a negative innovation variance): it must stay well posed for hours.
    est = DriveEstimator(0.58)
    est.start(0.0, 0.0, OMEGA, angle_sigma=1e-3, speed_sigma=1e-3)
    for k in range(1, 50_001):
        t = k * 1e-3
        est.predict(t)
        est.update_motor_angle((OMEGA * t) % (2 * math.pi))
        est.update_motor_speed(OMEGA)
        p = est.p
        assert p[0][0] > 0 and p[1][1] > 0 and p[2][2] > 0
    e = est.estimate()
    assert e.angle == pytest.approx(OMEGA * 50.0, abs=1e-9)
    assert e.speed == pytest.approx(OMEGA, rel=1e-12) and abs(e.acceleration) < 1e-6
    assert est.jitter_s < 1e-6


def test_the_stamp_jitter_is_learnt_from_the_innovations() -> None:
    rng = np.random.default_rng(3)
    est = DriveEstimator(0.58)
    est.start(0.0, 0.0, OMEGA, angle_sigma=1e-3, speed_sigma=1e-3)
    half_width = 3e-4                                   # uniform ±0.3 ms: rms 0.173 ms
    for k in range(1, 5001):
        stamp = k * 1e-3 + half_width * (2 * rng.random() - 1)
        est.predict(stamp)
        est.update_motor_angle((OMEGA * k * 1e-3) % (2 * math.pi))
    assert est.jitter_s == pytest.approx(half_width / math.sqrt(3), rel=0.15)
    assert est.estimate().speed == pytest.approx(OMEGA, rel=1e-3)


def test_a_speed_step_is_reacquired() -> None:
    est = DriveEstimator(0.58)
    est.start(0.0, 0.0, 4 * 2 * math.pi, angle_sigma=1e-3, speed_sigma=1e-3)
    phi = 0.0
    for k in range(1, 3001):
        w = 2 * math.pi * (4.0 if k < 1000 else 6.0)
        phi += w * 1e-3
        est.predict(k * 1e-3)
        est.update_motor_angle(phi % (2 * math.pi))
        est.update_motor_speed(w)
    assert est.inflations >= 1
    assert est.estimate().speed == pytest.approx(OMEGA, rel=1e-6)


def test_a_phase_the_angles_contradict_for_longer_than_a_backlog_lasts_is_reacquired() -> None:
    # An estimate 2.8 rad off the commands while the rates agree: its angles look like late stamps
    # (a stalled publisher's backlog) and are skipped, but a backlog lasts no longer than max_late_s.
    # Before that bound an estimate left 2.8 rad off (test_real_streams' late_after_start) stayed so.
    est = DriveEstimator(0.58, max_late_s=0.5)
    est.start(0.0, 2.8, OMEGA, angle_sigma=1e-3, speed_sigma=1e-6)
    offsets = []
    for k in range(1, 1001):
        t = k * 2e-3
        est.predict(t)
        est.update_motor_speed(OMEGA)
        est.update_motor_angle((OMEGA * t) % (2 * math.pi))
        offsets.append(est.estimate().angle - OMEGA * t)
    assert est.phase_reacquisitions == 1
    assert 240 <= est.late_stamps <= 260                     # 0.5 s of 2 ms commands, then taken
    assert max(abs(o) for o in offsets[300:]) < 1e-6
    assert est.estimate().speed == pytest.approx(OMEGA, rel=1e-9)


def test_a_backlog_within_max_late_s_is_skipped_and_the_phase_kept() -> None:
    # A 500 Hz loop stalls from 1.0 s to 1.2 s, then sends its 100 owed ticks 20 µs apart (tick
    # 600's slot passes meanwhile: lost) and goes on on time. The backlog's angles are late stamps:
    # skipped (no re-acquisition inside max_late_s), and the drive stays on the schedule ω t.
    # Before: angles fused first, it ended 1.1 rad off; rates first, every later angle was skipped
    # (491), the phase held 4 mrad off by the speed alone.
    est = DriveEstimator(0.58, max_late_s=0.5)
    est.start(0.0, 0.0, OMEGA, angle_sigma=1e-3, speed_sigma=1e-6)
    ticks = [*range(1, 500), *range(500, 600), *range(601, 1000)]
    worst = 0.0
    for k in ticks:
        t = 1.2 + (k - 500) * 2e-5 if 500 <= k < 600 else k * 2e-3
        est.predict(t)
        est.update_motor_speed(OMEGA)
        est.update_motor_angle((OMEGA * k * 2e-3) % (2 * math.pi))
        worst = max(worst, abs(est.estimate().angle - OMEGA * t))
    assert est.phase_reacquisitions == 0
    assert 90 <= est.late_stamps <= 100                # the backlog's, and no later angle
    assert worst < 0.01                          # rad: 0.27 ms of the motion at 6 Hz


def _speed_change(t: float, w1: float, w2: float, t_step: float, ramp_s: float) -> tuple[float, float]:
    """(φm [rad], ω [rad/s]) of a drive at w1 that ramps linearly to w2 over ramp_s from t_step."""
    if t < t_step:
        return w1 * t, w1
    d = min(t - t_step, ramp_s)
    phi = w1 * t_step + w1 * d + 0.5 * (w2 - w1) / ramp_s * d * d + w2 * max(t - t_step - ramp_s, 0.0)
    return phi, w1 + (w2 - w1) * d / ramp_s


@pytest.mark.parametrize(("w2", "ramp_s"), [(0.8 * OMEGA, 1e-3), (0.8 * OMEGA, 0.2), (1.2 * OMEGA, 1e-3),
                                            (0.5 * OMEGA, 0.05), (0.0, 0.3)],
                         ids=["step_down", "ramp_down", "step_up", "halved_in_50ms", "to_rest"])
def test_a_stream_of_angles_alone_follows_its_changes_of_speed(params: FishParams, w2: float, ramp_s: float) -> None:
    # Angles without speeds at 500 Hz, stamped 0-0.3 ms late: slow-downs (steps, ramps, to rest) and
    # a speed-up. Nothing but the angles says the speed changed, so a rule that takes angles behind
    # the estimate for late stamps must not take a slow-down for one (an envelope-based rule that
    # helped stalled publishers left these drives up to π rad and 100 rad/s off).
    rng = np.random.default_rng(1)
    track = DriveTrack(params)
    angle_err, speed_err = [], []
    for k in range(4000):
        t = k * 2e-3
        stamp = t + abs(rng.normal(0.0, 1e-4))
        phi, w = _speed_change(t, OMEGA, w2, 3.0, ramp_s)
        track.push(Command(1000.0 + stamp, motor_angle=phi % (2 * math.pi)))
        if t > 0.5:
            est = track.estimate()
            off = est.angle - _speed_change(stamp, OMEGA, w2, 3.0, ramp_s)[0]
            angle_err.append(abs((off + math.pi) % (2 * math.pi) - math.pi))
            speed_err.append(abs(est.speed - w))
    assert max(angle_err) < 0.05, (max(angle_err), np.percentile(angle_err, 99))
    assert np.mean(speed_err) < 0.1, np.mean(speed_err)
    assert track.estimator.late_stamps == 0
