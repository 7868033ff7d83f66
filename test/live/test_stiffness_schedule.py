"""The variable-stiffness AES: a rate-limited, hysteretic setpoint inside its bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.live.stiffness_schedule import (
    ScheduleSettings,
    ScheduleTable,
    StiffnessFollower,
    StiffnessScheduler,
)
from fish_twin.model.errors import ParameterError


def test_the_setpoint_respects_its_rate_limit_and_bounds() -> None:
    follower = StiffnessFollower(lower=0.2, upper=6.0, time_constant_s=0.26, hysteresis=0.02)
    rng = np.random.default_rng(5)
    t, values, times = 0.0, [], []
    for _ in range(20_000):
        t += float(rng.uniform(0.0, 2e-3))                 # uneven (and repeated) stamps
        target = float(rng.choice([-1.0, 0.1, 3.0, 7.5, 5.9])) if rng.random() < 0.01 else follower.target
        values.append(follower.update(t, target))
        times.append(t)
    v, tt = np.asarray(values), np.asarray(times)
    assert np.all(v >= 0.2) and np.all(v <= 6.0)
    rate = (6.0 - 0.2) / 0.26
    assert np.all(np.abs(np.diff(v)) <= rate * np.diff(tt) + 1e-12)
    assert np.max(np.abs(np.diff(v)) / np.maximum(np.diff(tt), 1e-12)) == pytest.approx(rate, rel=1e-9)


def test_it_reaches_the_target_in_the_time_the_rate_allows() -> None:
    follower = StiffnessFollower(lower=0.0, upper=4.0, time_constant_s=0.5, hysteresis=0.0)
    dt = 1e-3
    reached = next(k * dt for k in range(1, 2000) if follower.update(k * dt, 3.0) == pytest.approx(3.0))
    assert reached == pytest.approx(3.0 / (4.0 / 0.5) + dt, abs=1.5 * dt)


def test_hysteresis_ignores_a_dithering_target() -> None:
    follower = StiffnessFollower(lower=0.0, upper=10.0, time_constant_s=0.1, hysteresis=0.05, initial=4.0)
    for k in range(1000):
        follower.update(k * 1e-3, 4.0 + 0.15 * math.sin(k))           # within ±5 % of 4.0
    assert follower.retargets == 0 and follower.value == 4.0
    follower.update(1.0, 4.5)
    assert follower.retargets == 1 and follower.target == 4.5


def test_the_table_interpolates_holds_and_learns() -> None:
    table = ScheduleTable.of([(2.0, 0.5), (4.0, 2.5), (8.0, 6.5)])
    assert table.at(3.0) == pytest.approx(1.5)
    assert table.at(1.0) == 0.5 and table.at(9.0) == 6.5
    table.learn(3.0, 1.2)
    assert table.at(3.05) == 1.2 and table.at(3.5) == pytest.approx(2.0)
    with pytest.raises(ParameterError):
        ScheduleTable.of([(2.0, 0.5), (2.0, 1.0)])


def test_setpoints_are_published_at_most_once_a_period_and_stop_when_settled() -> None:
    table = ScheduleTable.of([(2.0, 0.5), (8.0, 6.5)])
    scheduler = StiffnessScheduler(table, ScheduleSettings(time_constant_s=0.2, publish_period_s=0.01))
    sent = []
    for k in range(3000):
        t = k * 1e-3
        f = 2.0 if t < 1.0 else 8.0
        value = scheduler.on_motor(t, 2 * math.pi * f)
        if value is not None:
            sent.append((t, value))
    times = np.asarray([s[0] for s in sent])
    assert np.all(np.diff(times) >= 0.01 - 1e-12)
    assert sent[-1][1] == pytest.approx(6.5)
    assert sent[-1][0] < 1.0 + 0.2 + 0.02             # nothing more once the target is reached
    assert scheduler.on_motor(5.0, float("nan")) is None


def test_a_reel_only_stream_gives_the_same_setpoints() -> None:
    from fish_twin.model.kinematics import reel_from_motor
    table = ScheduleTable.of([(2.0, 0.5), (8.0, 6.5)])
    both = StiffnessScheduler(table, ScheduleSettings(), eccentric_ratio=0.6)
    reel_only = StiffnessScheduler(table, ScheduleSettings(), eccentric_ratio=0.6)
    omega = 2 * math.pi * 5.0
    for k in range(2000):
        t = k * 1e-3
        reel = reel_from_motor((omega * t) % (2 * math.pi), omega, 0.6)
        a = both.on_command(t, motor_speed=omega)
        b = reel_only.on_command(t, reel_angle=float(reel.angle), reel_rate=float(reel.rate))
        assert a == pytest.approx(b, rel=1e-9) if a is not None else b is None
    assert both.follower.value == pytest.approx(table.at(5.0))
