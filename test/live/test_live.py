"""The message-by-message path (DriveTrack, TailIntegrator, PowerWindow) reproduces the batch
steady state, whichever joints the commands carry, and refuses bad commands without side effects."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.live.command import Command, CommandRejected, DriveTrack, StreamEvent
from fish_twin.live.power_window import POWER_STATS_FIELDS, PowerSource, PowerStats, PowerWindow
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.kinematics import reel_from_motor
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import VarianceQuadratic
from fish_twin.model.transmission import power_split

F_HZ = 6.0
OMEGA = 2 * math.pi * F_HZ


def commands(params: FishParams, mode: str, seconds: float, jitter: float = 0.2):
    rng = np.random.default_rng(1)
    t = 0.0
    while t < seconds:
        phi = (OMEGA * t) % (2 * math.pi)
        reel = reel_from_motor(phi, OMEGA, params.transmission.eccentric_ratio)
        if mode == "motor":
            yield Command(t, motor_angle=phi, motor_speed=OMEGA)
        elif mode == "motor_no_speed":
            yield Command(t, motor_angle=phi)
        elif mode == "reel":
            yield Command(t, reel_angle=float(reel.angle), reel_rate=float(reel.rate))
        else:
            yield Command(t, reel_angle=float(reel.angle))
        t += 1e-3 * (1 + jitter * (rng.random() - 0.5))


@pytest.mark.parametrize(("mode", "tol", "hydro"), [
    ("motor", 1e-4, "morison"), ("motor_no_speed", 1e-3, "morison"), ("reel", 1e-4, "morison"),
    ("reel_no_rate", 2e-3, "morison"), ("motor", 1e-4, "morison_reactive")])
def test_live_path_matches_steady_state(morison_params: FishParams, reactive_params: FishParams, mode: str,
                                        tol: float, hydro: str) -> None:
    params = reactive_params if hydro == "morison_reactive" else morison_params
    k2, k1 = params.pes_stiffness, params.aes_stiffness
    integ = TailIntegrator(params, k2)
    window = PowerWindow(6, aes_stiffness=k1, pes_stiffness=k2)
    last = None
    for cmd in commands(params, mode, 4.0):
        sample = integ.push(cmd)
        if sample is None:                     # a first angle alone fixes neither speed nor branch
            assert mode in ("motor_no_speed", "reel_no_rate") and cmd.stamp_s == 0.0
            continue
        a, b = power_split(sample.loads.joint_torque, sample.drive, params)
        out = window.add(cmd.stamp_s, integ.track.motor_angle(), float(a), float(b), float(a + k1 * b), OMEGA)
        last = out or last
    assert last is not None and last.cycles == 6
    traj = periodic_steady_state(params, F_HZ, k2)
    a, b = traj.power_split()
    quad = VarianceQuadratic.from_samples(a[0], b[0])
    assert last.power_mean == pytest.approx(float((a + k1 * b).mean()), rel=tol)
    assert last.power_var == pytest.approx(float(quad.variance(k1)), rel=tol)
    assert -last.ab_cov / last.b_var == pytest.approx(float(quad.unconstrained_optimum), rel=tol)
    assert last.window_duration_s == pytest.approx(1.0, rel=1e-9)


def test_track_refuses_without_changing_state(params: FishParams) -> None:
    track = DriveTrack(params, max_gap_s=0.5)
    track.push(Command(1.0, motor_angle=0.1, motor_speed=OMEGA))
    track.push(Command(1.001, motor_angle=0.1 + OMEGA * 1e-3, motor_speed=OMEGA))
    before = track.drive_at(1.001)
    for bad, reason in ((Command(1.0005, motor_angle=0.2, motor_speed=OMEGA), "stamp_out_of_order"),
                        (Command(1.001, motor_angle=0.2, motor_speed=OMEGA), "duplicate"),
                        (Command(1.002, motor_angle=math.nan, motor_speed=OMEGA), "non_finite"),
                        (Command(1.002, motor_angle=0.3, motor_speed=1e6), "out_of_range"),
                        (Command(1.002, reel_angle=1.5, reel_rate=0.0), "out_of_range"),
                        (Command(5000.0, motor_angle=0.3, motor_speed=OMEGA), "stamp_jump"),
                        (Command(1.002), "no_data")):
        with pytest.raises(CommandRejected) as err:
            track.push(bad)
        assert err.value.reason == reason
    assert track.drive_at(1.001) == before
    assert track.push(Command(2.0, motor_angle=1.0, motor_speed=OMEGA)) is StreamEvent.STARTED   # after a gap
    assert not track.ready


def test_controller_restart_starts_the_stream_again(params: FishParams) -> None:
    # Stamps that jump back by more than the gap (a restarted controller, its clock from zero) restart
    # the stream; so do ten commands that follow one another a little before the last stamp.
    track = DriveTrack(params, max_gap_s=0.5)
    for k in range(100):
        track.push(Command(50.0 + k * 1e-3, motor_angle=OMEGA * k * 1e-3, motor_speed=OMEGA))
    assert track.push(Command(1.0, motor_angle=0.0, motor_speed=OMEGA)) is StreamEvent.STARTED
    for k in range(1, 100):
        track.push(Command(1.0 + k * 1e-3, motor_angle=OMEGA * k * 1e-3, motor_speed=OMEGA))
    events = []
    for k in range(12):                      # a restart 0.05 s back: out of order, then a stream of its own
        try:
            events.append(track.push(Command(1.049 + k * 1e-3, motor_angle=0.0, motor_speed=OMEGA)))
        except CommandRejected as exc:
            events.append(exc.reason)
    assert events[:9] == ["stamp_out_of_order"] * 9
    assert events[9] is StreamEvent.STARTED and events[10] is StreamEvent.CONTINUED
    assert track.restarts == 2


def test_stats_layout_roundtrip() -> None:
    values = [float(i) for i in range(len(POWER_STATS_FIELDS) - 1)] + [1.0]
    assert PowerStats.from_list(values).to_list() == values
    assert PowerStats.from_list(values).power_source is PowerSource.MEASURED
    with pytest.raises(ValueError, match="power_source"):
        PowerStats.from_list([*values[:-1], 14.0])
    with pytest.raises(ValueError, match="need"):
        PowerStats.from_list(values[:-1])
    with pytest.raises(ValueError, match="NaN"):
        PowerStats.from_list([math.nan] * len(values))


def test_a_backlog_burst_does_not_make_the_next_ordinary_step_a_hole() -> None:
    # 500 Hz samples of a 6 Hz motor; a stalled source's backlog of 75 samples 50 µs apart, then
    # ordinary steps and one of 6 ms (3 periods, more than 1/32 of a cycle). Only a step over
    # 8 typical spacings is a hole: the burst must not shrink the typical spacing to its own.
    omega = 2 * math.pi * 6.0
    window = PowerWindow(6, aes_stiffness=0.5, pes_stiffness=1.0)
    t, steps = 0.0, [2e-3] * 1000 + [5e-5] * 75 + [2e-3] * 5 + [6e-3] + [2e-3] * 500
    for dt in steps:
        t += dt
        window.add(t, (omega * t) % (2 * math.pi), 1.0, 0.1, 1.05, omega)
    assert window.gaps == 0
    window.add(t + 0.03, (omega * (t + 0.03)) % (2 * math.pi), 1.0, 0.1, 1.05, omega)   # 15 periods: a hole
    assert window.gaps == 1
