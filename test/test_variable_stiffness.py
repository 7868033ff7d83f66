"""The variable-stiffness AES, live: the graph on a 2-8 Hz mission profile against the offline run.

``run_twin.py --schedule --profile ... --record`` runs stiffness_scheduler beside the twin and
motor_power follows its setpoints; the recorded bag, measured by ``fish-twin profile --bag``,
must agree with the same profile run offline through the live layer, each κ1 applied where
motor_power applied it (``aes/stiffness``), within 2 % in energy and power variance, and its
setpoints must be rate-limited, inside the actuator's range, and settled well before each hold ends
within the hysteresis band about the schedule's κ1*.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from fish_twin.bag.profile import read_profile_run
from fish_twin.cli.main import main
from fish_twin.live.profile_run import fresh_window_starts, profile_metrics, run_profile
from fish_twin.live.stiffness_schedule import ScheduleSettings, StiffnessScheduler, model_table
from fish_twin.model.mission_profile import FrequencyProfile
from fish_twin.model.params import FishParams

from .graph_process import running_graph

pytestmark = [pytest.mark.ros, pytest.mark.timeout(180)]

# 4 s at 2 Hz (the scheduler has settled before the span compared), a ramp up to 6 Hz, a step
# down to 3 Hz, a step up to 8 Hz.
PROFILE = "0:2,4:2,5.5:6,8:6,8:3,10.5:3,10.5:8,13:8"
RATE_HZ = 500.0           # at 1 kHz six processes and the recorder saturate two cores (docs/design.md)
GRID = [1.0 + 0.25 * k for k in range(37)]          # stiffness_scheduler's default grid


def test_live_schedule_matches_the_offline_run(params: FishParams, domain: int, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "profile_bag"
    # 16 s from "all nodes ready": the profile's 13 s, the last window past it, and the commander's
    # own wait for its subscribers.
    # The launcher subscribes reliably to its own commander: a command lost on the step to 8 Hz
    # changes the drive estimate's transient there (peak power 188 W instead of 208 W in a CI run).
    with running_graph(domain, "--schedule", "--profile", PROFILE, "--record", str(bag), "--duration", "16",
                       "--param", f"reel_commander:rate_hz:={RATE_HZ}") as graph:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        assert graph.proc.wait(60) == 0, graph.output()
    live = read_profile_run(bag)
    profile = FrequencyProfile.parse(PROFILE)
    table, minimum = model_table(params, params.pes_stiffness, GRID)
    scheduler = StiffnessScheduler(table, ScheduleSettings(), minimum=minimum)
    # The offline windows on the recording's cycles: a CI run's motor_power began its windows two
    # cycles after the offline run's first (0.5 s vs 1.5 s), which alone moved the variance 16 %.
    offline = run_profile(params, profile, pes_stiffness=params.pes_stiffness, scheduler=scheduler, rate_hz=RATE_HZ,
                          align_to=fresh_window_starts(live.windows))
    start, end = 4.0, 13.0
    got = profile_metrics(live.t, live.power, live.windows, start_s=start, end_s=end)
    nominal = got.relative_difference(offline.scheduled_metrics(start_s=start, end_s=end))
    # The power chain: offline with each κ1 from the sample motor_power applied it to (aes/stiffness).
    # A scheduler that lagged on a loaded machine has its setpoints act late: 115 ms once, the
    # power variance then 19.5 % off the offline run's timing (bag/profile.py).
    assert live.applied and live.applied[0][0] <= start, live.applied[:3]
    # The graph waits on discovery (run_twin's discovery_waits), not on luck: the bag holds the
    # commander's first command (φm = 0), and the first κ1 is installed at the start, not when
    # motor_power happens to match the scheduler (a CI run: most likely ~4.4 s late, the first κ1 at 4.378 s).
    with AnyReader([bag]) as reader:
        commands = [c for c in reader.connections if c.topic == "/fish/reel/command"]
        _, _, raw = next(reader.messages(connections=commands))
        assert reader.deserialize(raw, commands[0].msgtype).position[0] == 0.0
    assert live.applied[0][0] < 1.0, live.applied[:3]
    carried = {round(k, 12) for _, k in live.stamped} | {round(live.applied[0][1], 12)}
    extra = {round(k, 12) for _, k in live.applied} - carried
    assert not extra, ("motor_power installed κ1 values no recorded setpoint carried",   # only setpoints
                       [(round(t, 4), k) for t, k in live.applied if round(k, 12) in extra],
                       [(round(t, 4), round(k, 6)) for t, k in live.stamped][-12:], len(live.stamped))
    timed = run_profile(params, profile, pes_stiffness=params.pes_stiffness,
                        scheduler=StiffnessScheduler(table, ScheduleSettings(), minimum=minimum), rate_hz=RATE_HZ,
                        align_to=fresh_window_starts(live.windows), replay=live.applied)
    expected = timed.scheduled_metrics(start_s=start, end_s=end)
    diff = got.relative_difference(expected)
    print(f"live vs offline: {diff}; on the offline timing {nominal}; setpoints late by up to "
          f"{max(live.lateness_s, default=0.0) * 1e3:.0f} ms")
    assert got.windows == expected.windows >= 3
    assert diff["energy_j"] < 0.02 and diff["power_var_w2"] < 0.02, (got, expected)
    # The setpoints: inside the actuator's range, rate-limited (receive times jitter by a few ms),
    # and settled at the end of each hold (below).
    f = scheduler.follower
    t_live = np.asarray([t for t, _ in live.setpoints])
    k_live = np.asarray([k for _, k in live.setpoints])
    assert np.all((k_live >= f.lower - 1e-12) & (k_live <= f.upper + 1e-12))
    assert np.all(np.abs(np.diff(k_live)) <= f.max_rate * (np.diff(t_live) + 0.02))
    stamps = np.asarray([t for t, _ in offline.setpoints])
    values = np.asarray([k for _, k in offline.setpoints])
    assert np.all(np.abs(np.diff(values)) <= f.max_rate * np.diff(stamps) + 1e-9)
    # Settled: the follower keeps its target T while the table's κ1*(f) stays within ± hysteresis h of it,
    # so where it settles depends on the commands it saw on the way: T in [κ1*/(1 + h), κ1*/(1 − h)]. (A
    # loaded CI run's live setpoint at the end of the 6 Hz hold was 4.26388 against the offline 4.26546.)
    # It has stopped moving well before the hold ends: a setpoint is published only when it moved.
    for hold_end, hold_hz in ((8.0, 6.0), (10.5, 3.0), (13.0, 8.0)):
        table_value = f.clamp(table.at(hold_hz))
        band = (table_value / (1.0 + f.hysteresis) - 1e-12, table_value / (1.0 - f.hysteresis) + 1e-12)
        for name, t_run, k_run in (("live", t_live, k_live), ("offline", stamps, values)):
            before = t_run < hold_end
            assert band[0] <= k_run[before][-1] <= band[1], (name, hold_end, k_run[before][-1], band)
            assert t_run[before][-1] < hold_end - 0.5, (name, hold_end, t_run[before][-4:], k_run[before][-4:])

    # The user's path: the CLI measures the same bag and reports the comparison.
    capsys.readouterr()
    assert main(["profile", "--profile", PROFILE, "--skip", "4", "--rate", str(RATE_HZ), "--bag", str(bag)]) == 0
    report = yaml.safe_load(capsys.readouterr().out)
    assert report["live"]["agrees_within_2_percent"] is True
    assert report["offline"]["scheduled"]["power_var_w2"] < report["offline"]["best_fixed"]["power_var_w2"]
