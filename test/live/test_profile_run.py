"""A mission profile through the live layer: the variable AES against the best fixed one.

Physics checked: at a constant frequency the live windows give tune's κ1* and the schedule
settles on it; a fixed AES stores and returns its energy (the profile's energy does not depend
on κ1); over a 2-8 Hz profile the time-domain best fixed κ1 is the steady-state mission
optimum of the profile's dwell times, and following κ1*(f) lowers the variance below it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fish_twin.live.power_window import PowerWindow
from fish_twin.live.profile_run import (
    ProfileRun,
    best_fixed_stiffness,
    fresh_window_starts,
    profile_metrics,
    run_profile,
)
from fish_twin.live.stiffness_schedule import ScheduleSettings, StiffnessScheduler, model_table
from fish_twin.model.analysis import tune
from fish_twin.model.design import _pes_batch, mission_quadratic
from fish_twin.model.mission_profile import FrequencyProfile
from fish_twin.model.params import FishParams

MISSION = FrequencyProfile.parse("0:2,3:2,5:8,8:8,8:4,11:4,11:6,14:6,16:2,19:2")
GRID = [1.0 + 0.25 * k for k in range(37)]


def scheduler(params: FishParams, settings: ScheduleSettings | None = None) -> StiffnessScheduler:
    table, minimum = model_table(params, params.pes_stiffness, GRID)
    return StiffnessScheduler(table, settings or ScheduleSettings(), minimum=minimum)


@pytest.fixture(scope="module")
def mission_run(params: FishParams) -> ProfileRun:
    return run_profile(params, MISSION, pes_stiffness=params.pes_stiffness, scheduler=scheduler(params))


def test_a_constant_frequency_gives_tunes_optimum(params: FishParams) -> None:
    run = run_profile(params, FrequencyProfile.parse("6"), pes_stiffness=params.pes_stiffness,
                      scheduler=scheduler(params), duration_s=6.0)
    settled = [w for w in run.windows if w.window_start_s >= 2.0]
    expected = tune(params, 6.0, params.pes_stiffness).aes_stiffness_optimal
    assert best_fixed_stiffness(settled) == pytest.approx(expected, rel=0.02)
    assert run.aes_stiffness[-1] == pytest.approx(expected, rel=0.03)      # within the hysteresis band
    fixed = run.fixed_metrics(best_fixed_stiffness(settled), start_s=2.0, end_s=6.0)
    assert run.scheduled_metrics(start_s=2.0, end_s=6.0).power_var_w2 == pytest.approx(fixed.power_var_w2, rel=0.01)


def test_a_fixed_aes_returns_what_it_stores(mission_run: ProfileRun) -> None:
    # ∫κ1 B dt is the change of the AES energy ½κ1β² (M9): nothing over a long profile.
    rigid = mission_run.fixed_metrics(0.0, start_s=2.0, end_s=19.0).energy_j
    for kappa in (1.0, 5.0):
        assert mission_run.fixed_metrics(kappa, start_s=2.0, end_s=19.0).energy_j == pytest.approx(rigid, rel=2e-4)


def test_the_best_fixed_aes_is_the_missions_steady_state_optimum(params: FishParams,
                                                                  mission_run: ProfileRun) -> None:
    windows = [w for w in mission_run.windows if w.window_start_s >= 2.0]
    # the profile's dwell times over the windows' span, each frequency in its steady state
    mission = MISSION.dwell(bin_hz=0.25, start_s=windows[0].window_start_s,
                            end_s=windows[-1].window_start_s + windows[-1].window_duration_s)
    offline = mission_quadratic(_pes_batch(params, mission, params.pes_stiffness, None), mission)
    # The windows also hold the tail's transients after steps and the ramps' own dynamics.
    assert best_fixed_stiffness(windows) == pytest.approx(float(offline.unconstrained_optimum), rel=0.01)


def test_the_variable_aes_beats_the_best_fixed_one_within_its_rate_limit(params: FishParams,
                                                                         mission_run: ProfileRun) -> None:
    windows = [w for w in mission_run.windows if w.window_start_s >= 2.0]
    fixed = best_fixed_stiffness(windows)
    best = mission_run.fixed_metrics(fixed, start_s=2.0, end_s=19.0)
    scheduled = mission_run.scheduled_metrics(start_s=2.0, end_s=19.0)
    assert scheduled.power_var_w2 < 0.9 * best.power_var_w2
    assert scheduled.energy_j == pytest.approx(best.energy_j, rel=0.01)
    k, t = mission_run.aes_stiffness, mission_run.t
    follower = scheduler(params).follower
    assert np.all(k >= follower.lower - 1e-12) and np.all(k <= follower.upper + 1e-12)
    assert np.all(np.abs(np.diff(k)) <= follower.max_rate * (np.diff(t) + 0.01) + 1e-9)
    # settled at the schedule's κ1*(f) in each hold (to the hysteresis band)
    for t_hold, f in ((7.5, 8.0), (10.5, 4.0), (13.5, 6.0), (18.5, 2.0)):
        i = int(np.searchsorted(t, t_hold))
        assert k[i] == pytest.approx(follower_target(params, f), rel=0.025), (t_hold, f)


def follower_target(params: FishParams, f: float) -> float:
    return scheduler(params).table.at(f)


def test_a_slower_actuator_saves_less(params: FishParams, mission_run: ProfileRun) -> None:
    slow = run_profile(params, MISSION, pes_stiffness=params.pes_stiffness,
                       scheduler=scheduler(params, ScheduleSettings(time_constant_s=3.0)))
    fast = mission_run.scheduled_metrics(start_s=2.0, end_s=19.0).power_var_w2
    assert slow.scheduled_metrics(start_s=2.0, end_s=19.0).power_var_w2 > fast
    assert math.isfinite(fast)


def test_a_recording_whose_windows_begin_late_is_compared_on_its_own_cycles(params: FishParams,
                                                                           mission_run: ProfileRun) -> None:
    # motor_power that took its first tail state 1.1 s into the profile (discovery under load): its
    # windows are the offline run's shifted by two cycles at 2 Hz.
    run = mission_run
    late = PowerWindow(6, aes_stiffness=0.0, pes_stiffness=params.pes_stiffness)
    windows = []
    for t, a, b, omega, kappa in zip(run.t, run.a, run.b, run.omega, run.aes_stiffness, strict=True):
        if t < 1.1:
            continue
        late.aes_stiffness = float(kappa)
        stats = late.add(float(t), MISSION.phase_at(float(t)) % (2 * math.pi), float(a), float(b),
                         float(a + kappa * b), float(omega))
        if stats is not None:
            windows.append(stats)
    starts = fresh_window_starts(windows)
    assert starts == [pytest.approx(1.5, abs=2e-3)]
    got = profile_metrics(run.t, run.power, windows, start_s=4.0, end_s=16.0)
    shifted = got.relative_difference(run.scheduled_metrics(start_s=4.0, end_s=16.0))
    aligned = run_profile(params, MISSION, pes_stiffness=params.pes_stiffness, scheduler=scheduler(params),
                          align_to=starts).scheduled_metrics(start_s=4.0, end_s=16.0)
    same = got.relative_difference(aligned)
    assert shifted["power_var_w2"] > 0.05 and shifted["energy_j"] < 1e-12
    assert same["power_var_w2"] < 1e-9 and same["energy_j"] < 1e-12 and got.windows == aligned.windows


def test_fresh_window_starts_are_the_first_and_those_after_a_hole(mission_run: ProfileRun) -> None:
    windows = mission_run.windows
    assert fresh_window_starts(windows) == [windows[0].window_start_s]
    holed = windows[:3] + windows[4:]
    assert fresh_window_starts(holed) == [windows[0].window_start_s, windows[4].window_start_s]


def test_a_replay_of_the_schedulers_own_timing_is_the_run_and_a_late_one_costs_variance(
        params: FishParams, mission_run: ProfileRun) -> None:
    rate = 1000.0                 # the mission_run fixture's (run_profile's default)
    # Each setpoint in force from the sample after its command, as motor_power applies it on time.
    on_time = [(0.0, float(mission_run.aes_stiffness[0]))] + [(t + 1.0 / rate, k) for t, k in mission_run.setpoints]
    again = run_profile(params, MISSION, pes_stiffness=params.pes_stiffness, scheduler=scheduler(params),
                        rate_hz=rate, replay=on_time)
    np.testing.assert_array_equal(again.aes_stiffness, mission_run.aes_stiffness)
    np.testing.assert_array_equal(again.power, mission_run.power)
    assert again.setpoints == mission_run.setpoints           # the scheduler's own, still listed
    # 100 ms late on every setpoint (a lagging scheduler): energy barely moves (κ1 stores and
    # returns, MODEL.md §5), the ramps' power does.
    late = run_profile(params, MISSION, pes_stiffness=params.pes_stiffness, scheduler=scheduler(params),
                       rate_hz=rate, replay=[(t + 0.1, k) for t, k in on_time])
    span = {"start_s": 2.0, "end_s": MISSION.duration_s}
    d = late.scheduled_metrics(**span).relative_difference(mission_run.scheduled_metrics(**span))
    assert d["energy_j"] < 0.02 and d["power_var_w2"] > 0.005, d


def test_a_recorded_window_a_float64_ulp_before_the_span_is_inside_it(mission_run: ProfileRun) -> None:
    # Recorded starts are epoch seconds in a float64: 4 s after an origin of 1.8e9 s reads 3.99999976 s.
    origin = 1_797_616_594.768759552
    shifted = [dataclasses.replace(w, window_start_s=(origin + w.window_start_s) - origin) for w in mission_run.windows]
    early = [s.window_start_s for w, s in zip(shifted, mission_run.windows, strict=True)
             if w.window_start_s < s.window_start_s - 1e-9 and s.window_start_s < 12.0]
    assert early
    for start in early:                 # the span begins where such a window does
        got = profile_metrics(mission_run.t, mission_run.power, shifted, start_s=start, end_s=16.0)
        want = mission_run.scheduled_metrics(start_s=start, end_s=16.0)
        assert got.windows == want.windows >= 3 and got.power_var_w2 == pytest.approx(want.power_var_w2, rel=1e-9)
