"""The drive estimator (φm, ω, α): exact on clean streams, learns the jitter, stays well posed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.live.drive_estimator import DriveEstimator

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
