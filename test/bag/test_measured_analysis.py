"""``fish-twin analyze --power measured``: κ1* of a real fish from a bag of its controller's commands
and its motor's measured power, recorded without the twin (MODEL.md §5, live use).

The "real fish" is another parameter set than the twin's (more fin drag, a heavier fin). Its
controller's stream is not our commander's: stamps jitter, commands drop, repeat and swap; the
motor driver samples on its own instants at another rate, with noise.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from fish_twin.bag.measured import measured_windows
from fish_twin.bag.observations import bag_observations
from fish_twin.bag.writer import BagWriter, typestore
from fish_twin.cli.main import main
from fish_twin.live.command import Command
from fish_twin.live.motor_from_tail import MotorFromTail
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.analysis import tune
from fish_twin.model.kinematics import drive_from_motor, reel_from_motor
from fish_twin.model.params import FishParams, load_params

F_HZ = 6.0
OMEGA = 2.0 * math.pi * F_HZ
T0_NS = 1_700_000_000 * 10**9        # the recording machine's clock at the start


def real_fish(params: FishParams) -> FishParams:
    """Another fish: more fin drag, a heavier fin (same transmission and spines)."""
    return params.replace(**{"fin_link.normal_drag_area": params.fin_link.normal_drag_area * 1.6,
                             "fin_link.mass": params.fin_link.mass * 1.3})


def true_power(fish: FishParams, seconds: float, rate_hz: float, omega: float = OMEGA) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], P_m [W]) of the fish from rest at the installed κ1, motor speed ω [rad/s] (M4–M12)."""
    integ, motor = TailIntegrator(fish, fish.pes_stiffness), MotorFromTail(fish)
    t_out, p_out = [], []
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        sample = integ.push(Command(t, motor_angle=(omega * t) % (2 * math.pi), motor_speed=omega))
        if sample is None:
            continue
        ld = sample.loads
        m = motor.sample(t, float(ld.theta1), float(ld.theta1_rate), float(ld.joint_torque), fish.aes_stiffness)
        t_out.append(t)
        p_out.append(m.power)
    return np.asarray(t_out), np.asarray(p_out)


def write_real_fish_bag(path: Path, fish: FishParams, *, measured: str, controller_offset_s: float = 0.0,
                        seconds: float = 8.0, seed: int = 0, measured_delay_s: float = 2e-4,
                        frequency_hz: float = F_HZ, names: tuple[str, str, str, str] = (
                            "/fish/reel/command", "/fish/motor/state_measured", "motor", "reel"),
                        reel_only: bool = False) -> None:
    """A bag of /fish/reel/command (1 kHz, degraded) and the measured power (500 Hz, 3 % noise).

    ``measured``: "state" (motor/state_measured, stamped on the driver's clock, with an encoder
    joint beside the motor's) or "power" (motor/power_measured, Float64, unstamped). The
    controller's stamps run ``controller_offset_s`` ahead of the driver's and the recorder's clock; a
    measurement reaches the recorder ``measured_delay_s`` (± a quarter of it) after its instant.
    ``names``: the commands' topic, the measured state's topic, the motor's and the reel's joints;
    ``reel_only``: the commands carry the reel joint alone (φD, φ̇D), as a reel servo's controller would.
    """
    command_topic, state_topic, motor_joint, reel_joint = names
    rng = np.random.default_rng(seed)
    omega = 2.0 * math.pi * frequency_hz
    ts = typestore()
    joint_state, header, time_ = (ts.types[n] for n in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                                         "builtin_interfaces/msg/Time"))
    f64 = ts.types["std_msgs/msg/Float64"]

    def stamp(ns: int) -> object:
        return time_(sec=ns // 10**9, nanosec=ns % 10**9)

    def joints(ns: int, names: list[str], pos: list[float], vel: list[float], eff: list[float]) -> bytes:
        msg = joint_state(header=header(stamp=stamp(ns), frame_id=""), name=names, position=np.array(pos),
                          velocity=np.array(vel), effort=np.array(eff))
        return bytes(ts.serialize_cdr(msg, msg.__msgtype__))

    events: list[tuple[int, str, bytes]] = []      # (receive time [ns], topic, CDR)
    a = fish.transmission.eccentric_ratio
    offset_ns = round(controller_offset_s * 1e9)
    for k in range(int(seconds * 1000)):
        if rng.random() < 0.02:
            continue                                              # dropped
        t = k * 1e-3 + rng.normal(0.0, 2e-4)                      # the controller's sending instant, jittered
        phi = (omega * t) % (2 * math.pi)
        reel = reel_from_motor(phi, omega, a)
        t_ns = T0_NS + round(t * 1e9)
        if reel_only:
            cdr = joints(t_ns + offset_ns, [reel_joint], [float(reel.angle)], [float(reel.rate)], [])
        else:
            cdr = joints(t_ns + offset_ns, [motor_joint, reel_joint], [phi, float(reel.angle)],
                         [omega, float(reel.rate)], [])
        receive = t_ns + round(abs(rng.normal(3e-4, 1e-4)) * 1e9)
        events.append((receive, command_topic, cdr))
        if rng.random() < 0.01:
            events.append((receive + 50_000, command_topic, cdr))               # repeated
    t_true, p_true = true_power(fish, seconds, 2000.0, omega)
    sampled = np.arange(0.00025, seconds - 0.01, 1 / 500.0)              # the driver's own instants
    p = np.interp(sampled, t_true, p_true)
    p += rng.normal(0.0, 0.03 * float(np.std(p_true[t_true > 2.0])), p.size)
    for t, power in zip(sampled, p, strict=True):
        t_ns = T0_NS + round(t * 1e9)
        receive = t_ns + round(abs(rng.normal(measured_delay_s, measured_delay_s / 4)) * 1e9)
        if measured == "state":
            omega = omega * (1 + rng.normal(0.0, 1e-3))
            cdr = joints(t_ns, ["encoder", "motor"], [0.0, (omega * t) % (2 * math.pi)], [0.0, omega],
                         [0.0, float(power) / omega])
            events.append((receive, state_topic, cdr))
        else:
            events.append((receive, "/fish/motor/power_measured",
                           bytes(ts.serialize_cdr(f64(data=float(power)), "std_msgs/msg/Float64"))))
    events.sort(key=lambda e: e[0])
    # Two neighbouring commands now and then arrive swapped.
    for i in range(5, len(events) - 1, 997):
        events[i], events[i + 1] = events[i + 1], events[i]
    writer = BagWriter(path, custom_data={"fish_twin.aes_stiffness": repr(fish.aes_stiffness)})   # no parameters
    writer.add_topic(command_topic, "sensor_msgs/msg/JointState")
    # Both measured topics, one of them empty, as bag_recorder subscribes them.
    writer.add_topic(state_topic, "sensor_msgs/msg/JointState")
    writer.add_topic("/fish/motor/power_measured", "std_msgs/msg/Float64")
    events.insert(0, (events[0][0] - 1, command_topic, b"\x00\x01\x00\x00truncated"))   # undecodable
    for receive, topic, cdr in events:
        writer.write(topic, receive, cdr)
    writer.close()


def analyse(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    capsys.readouterr()
    assert main(["analyze", *args]) == 0
    return yaml.safe_load(capsys.readouterr().out)


@pytest.mark.parametrize("measured", ["state", "power"])
def test_a_real_fish_bag_gives_the_real_fishs_optimum(params: FishParams, tmp_path: Path, measured: str,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    fish = real_fish(params)
    bag = tmp_path / "bag"
    write_real_fish_bag(bag, fish, measured=measured)
    summary = analyse(capsys, str(bag), "--skip-s", "2", "--out", str(tmp_path / "out"))
    real = tune(fish, F_HZ, fish.pes_stiffness)
    own = tune(params, F_HZ, params.pes_stiffness).aes_stiffness_optimal
    assert abs(own / real.aes_stiffness_optimal - 1) > 0.05          # the twin's own fish answers otherwise
    print(f"{measured}: κ1* {summary['aes_stiffness_optimal']:.4f} against the real fish's "
          f"{real.aes_stiffness_optimal:.4f} (the twin's {own:.4f}); {summary['windows']} windows, "
          f"{summary['samples']} samples, commands refused {summary['commands_refused']}")
    assert summary["power_source"] == "measured"                        # auto: the bag records it
    assert summary["measured_topic"] == f"/fish/motor/{'state_measured' if measured == 'state' else 'power_measured'}"
    assert summary["aes_stiffness_optimal"] == pytest.approx(real.aes_stiffness_optimal, rel=0.02)
    assert summary["variance_rigid"] == pytest.approx(real.variance_rigid, rel=0.05)
    assert summary["windows"] >= 5
    assert summary["commands_refused"].get("duplicate", 0) > 0          # the repeats were refused, not used twice
    assert summary["commands_refused"]["undecodable"] == 1
    assert summary["aes_stiffness_source"] == "bag metadata"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["power.png", "summary.yaml", "variance.png",
                                                                   "windows.csv"]


def test_reel_only_commands_give_the_motor_angle_and_the_optimum(params: FishParams, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """A controller that commands the reel alone (φD, φ̇D): the motor angle and speed come from M1's inverse,
    as in tail_dynamics, and the windows and κ1* are the real fish's."""
    fish = real_fish(params)
    bag = tmp_path / "bag"
    write_real_fish_bag(bag, fish, measured="state", reel_only=True)
    summary = analyse(capsys, str(bag), "--skip-s", "2")
    print(f"reel only: κ1* {summary['aes_stiffness_optimal']:.4f}, {summary['windows']} windows")
    assert summary["windows"] >= 5
    assert summary["aes_stiffness_optimal"] == pytest.approx(tune(fish, F_HZ, fish.pes_stiffness).aes_stiffness_optimal,
                                                             rel=0.02)


def test_unsynchronised_clocks_are_analysed_by_receive_time(params: FishParams, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """A controller whose stamps run 37 s ahead of the motor driver's: by header stamps nothing pairs
    (a clear error says what to try), by the bag's receive time the optimum is the real fish's."""
    fish = real_fish(params)
    bag = tmp_path / "bag"
    write_real_fish_bag(bag, fish, measured="state", controller_offset_s=37.0)
    capsys.readouterr()
    assert main(["analyze", str(bag), "--skip-s", "2"]) == 2
    err = capsys.readouterr().err
    assert "0 of" in err and "--stamps receive" in err, err
    summary = analyse(capsys, str(bag), "--skip-s", "2", "--stamps", "receive")
    assert summary["aes_stiffness_optimal"] == pytest.approx(tune(fish, F_HZ, fish.pes_stiffness).aes_stiffness_optimal,
                                                             rel=0.02)


def test_a_controllers_own_topic_and_joint_names_are_named(params: FishParams, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Commands on /ctrl/tail_cmd (joints m, r), the driver's state on /driver/joint_states: found by name."""
    fish = real_fish(params)
    bag = tmp_path / "bag"
    write_real_fish_bag(bag, fish, measured="state", names=("/ctrl/tail_cmd", "/driver/joint_states", "m", "r"))
    capsys.readouterr()
    assert main(["analyze", str(bag), "--power", "measured"]) == 2
    assert "--command-topic" in capsys.readouterr().err
    assert main(["analyze", str(bag), "--command-topic", "/driver/joint_states", "--measured-topic",
                 "/fish/motor/power_measured", "--command-joints", "m,r"]) == 2
    assert "no usable command on /driver/joint_states" in capsys.readouterr().err   # its joints are not m, r
    summary = analyse(capsys, str(bag), "--skip-s", "2", "--command-topic", "/ctrl/tail_cmd",
                      "--measured-topic", "/driver/joint_states", "--command-joints", "m,r")
    assert (summary["command_topic"], summary["measured_topic"]) == ("/ctrl/tail_cmd", "/driver/joint_states")
    # The same names for calibration: one observation of the measured power at 6 Hz.
    (obs,) = bag_observations(bag, command_topic="/ctrl/tail_cmd", measured_topic="/driver/joint_states",
                              command_joints=("m", "r"), pes_stiffness=fish.pes_stiffness)
    assert set(obs.coefficients) == {"power"} and obs.frequency_hz == pytest.approx(F_HZ, rel=1e-4)
    assert summary["aes_stiffness_optimal"] == pytest.approx(tune(fish, F_HZ, fish.pes_stiffness).aes_stiffness_optimal,
                                                             rel=0.02)


def test_a_known_measurement_delay_is_taken_off(params: FishParams, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """An unstamped power that reaches the recorder 1 ms after the motor's instant is timed 1 ms late:
    κ1* comes out ~5 % low at 6 Hz. ``--measured-delay-s 0.001`` takes the delay off."""
    fish = real_fish(params)
    bag = tmp_path / "bag"
    write_real_fish_bag(bag, fish, measured="power", measured_delay_s=1e-3)
    real = tune(fish, F_HZ, fish.pes_stiffness).aes_stiffness_optimal
    late = analyse(capsys, str(bag), "--skip-s", "2")["aes_stiffness_optimal"]
    fixed = analyse(capsys, str(bag), "--skip-s", "2", "--measured-delay-s", "0.001")
    print(f"1 ms late: κ1* {late / real - 1:+.4f}; corrected {fixed['aes_stiffness_optimal'] / real - 1:+.4f}")
    assert late / real - 1 < -0.03
    assert fixed["measured_delay_s"] == 0.001
    assert fixed["aes_stiffness_optimal"] == pytest.approx(real, rel=0.005)


def test_the_pairing_recovers_a_closed_form_optimum(params: FishParams) -> None:
    """P_meas = κ1,inst·B + A with A = 3 W − κ·B exactly: κ1* = κ (M14), whatever the stamps' jitter and the
    measurement instants; a doubled κ1,inst leaves it unchanged (A = P − κ1,inst·B)."""
    rng = np.random.default_rng(1)
    stamps = np.sort(np.arange(0.0, 6.0, 1e-3) + rng.normal(0.0, 1e-4, 6000))
    commands = [Command(float(t), motor_angle=float((OMEGA * t) % (2 * math.pi)), motor_speed=OMEGA) for t in stamps]
    t_m = np.arange(0.0003, 5.99, 1 / 700.0)
    drive = drive_from_motor(OMEGA * t_m, OMEGA, params)
    b = np.asarray(drive.beta) * np.asarray(drive.beta_rate)
    kappa = 2.7
    for installed in (0.5, 1.0):
        p = installed * b + 3.0 - kappa * b
        run = measured_windows(commands, list(zip(t_m.tolist(), p.tolist(), strict=True)), params,
                               aes_stiffness=installed, pes_stiffness=params.pes_stiffness, cycles=6)
        assert len(run.windows) >= 4 and run.unpaired == 0
        for w in run.windows:
            assert -w.ab_cov / w.b_var == pytest.approx(kappa, rel=2e-3)
            assert w.a_mean == pytest.approx(3.0, abs=0.02)
            assert w.frequency_hz == pytest.approx(F_HZ, rel=1e-3)


def test_bad_measured_analyses_exit_2_with_a_message(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "only_commands"
    writer = BagWriter(bag)
    writer.add_topic("/fish/reel/command", "sensor_msgs/msg/JointState")
    writer.close()
    for args, needle in (([str(bag), "--power", "measured"], "motor/state_measured or"),
                         ([str(bag), "--power", "measured", "--window-cycles", "0"], "at least 1"),
                         ([str(bag), "--power", "measured", "--command-joints", "motor"], "MOTOR,REEL"),
                         ([str(tmp_path / "none"), "--power", "measured"], "does not exist")):
        capsys.readouterr()
        try:
            code = main(["analyze", *args])
        except SystemExit as exc:                       # argparse's refusal of an option
            code = exc.code
        assert code == 2, args
        assert needle in capsys.readouterr().err, args


def test_calibration_from_a_real_fishs_measured_bags_recovers_it(params: FishParams, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Two bags of the real fish (4 and 6 Hz), its measured power alone: ``calibrate`` from the twin's own
    parameters finds its fin drag (×1.6) and fin mass (×1.3). The bags carry no κ2: it is given."""
    fish = real_fish(params)
    bags = []
    for f in (4.0, 6.0):
        bags.append(tmp_path / f"fish_{f:g}hz")
        write_real_fish_bag(bags[-1], fish, measured="state", frequency_hz=f, seed=int(f))
    out = tmp_path / "fitted.yaml"
    argv = ["calibrate", "--bag", str(bags[0]), "--bag", str(bags[1]), "--bag-pes-stiffness", str(fish.pes_stiffness),
            "--free", "fin_link.normal_drag_area=1e-4:0.02:log", "--free", "fin_link.mass=1e-3:0.05:log",
            "--jobs", "1", "--out", str(out)]
    capsys.readouterr()
    without_k2 = [a for a in argv if a not in ("--bag-pes-stiffness", str(fish.pes_stiffness))]
    assert main(without_k2) == 2 and "--bag-pes-stiffness" in capsys.readouterr().err
    assert main(argv) == 0, capsys.readouterr().err
    fitted = load_params(out)
    for name, got, true, start in (
            ("drag", fitted.fin_link.normal_drag_area, fish.fin_link.normal_drag_area,
             params.fin_link.normal_drag_area),
            ("mass", fitted.fin_link.mass, fish.fin_link.mass, params.fin_link.mass)):
        print(f"{name}: start {start:.6g}, fitted {got:.6g}, the real fish {true:.6g} ({got / true - 1:+.4f})")
        assert got == pytest.approx(true, rel=0.01), name
    real = tune(fish, F_HZ, fish.pes_stiffness).aes_stiffness_optimal
    assert tune(fitted, F_HZ, fish.pes_stiffness).aes_stiffness_optimal == pytest.approx(real, rel=0.01)
    # Cross-validated over 2 s blocks, one group per bag (issue 12): the blocks and their groups come
    # from the measured bags as from the twin's; the choice and the held-out errors are recorded.
    cv_out = tmp_path / "cv.yaml"
    assert main([*argv[:-2], "--cv", "groups", "--bag-block-s", "2", "--prior-width", "0.7",
                 "--prior-strength", "0,3", "--out", str(cv_out)]) == 0, capsys.readouterr().err
    assert "leave one group out, 2 folds over 4 units" in capsys.readouterr().out     # 2 blocks of each 6 s
    cv_fit = load_params(cv_out)
    cv = json.loads(cv_fit.provenance["cross_validation"])
    assert sorted(cv["held_out_errors"]) == sorted(f"{b.name}#{k}" for b in bags for k in range(2))
    # The other bag predicts each held-out one to ~0.1 % (the start: 9 %); no prior helps data this good.
    assert cv["chosen_strength"] == 0.0 and cv["cv_error"]["0"] < 0.01 < cv["cv_error"]["3"]
    assert cv_fit.fin_link.normal_drag_area == pytest.approx(fish.fin_link.normal_drag_area, rel=0.02)
    assert cv_fit.fin_link.mass == pytest.approx(fish.fin_link.mass, rel=0.02)
