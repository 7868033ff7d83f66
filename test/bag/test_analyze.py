"""simulate --bag → analyze reproduces the offline tune; bad bags and paths give exit code 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from fish_twin.bag.analyze import _installed_stiffness, _Joined
from fish_twin.cli.main import main
from fish_twin.live.power_window import PowerSource, PowerStats
from fish_twin.model.analysis import cycle_metrics, tune
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory) -> Path:
    bag = tmp_path_factory.mktemp("sim") / "bag"
    assert main(["simulate", "--frequency", "6", "--bag", str(bag), "--duration", "8"]) == 0
    return bag


def _summaries(capsys, *bags: Path) -> list[dict]:
    """``fish-twin analyze`` of each bag: its YAML summary."""
    out = []
    capsys.readouterr()
    for bag in bags:
        assert main(["analyze", str(bag)]) == 0
        out.append(yaml.safe_load(capsys.readouterr().out))
    return out


def test_simulated_bag_analysis_matches_offline_tune(params: FishParams, sim_bag: Path, tmp_path: Path,
                                                     capsys) -> None:
    capsys.readouterr()
    out = tmp_path / "analysis"
    assert main(["analyze", str(sim_bag), "--out", str(out)]) == 0
    summary = yaml.safe_load(capsys.readouterr().out)
    offline = tune(params, 6.0, params.pes_stiffness)
    assert summary["aes_stiffness_optimal"] == pytest.approx(offline.aes_stiffness_optimal, rel=0.005)
    assert summary["variance_rigid"] == pytest.approx(offline.variance_rigid, rel=0.005)
    assert summary["eta_r"] == pytest.approx(offline.eta_r, rel=0.005)
    assert summary["stock_thickness_mm"] == pytest.approx(offline.stock_thickness * 1e3)
    assert summary["aes_stiffness_source"] == "motor/power_stats"
    assert summary["windows"] >= 5
    # Thrust averaged over the analysed whole cycles (the start-up transient left out) is the model's.
    steady = cycle_metrics(periodic_steady_state(params, 6.0, params.pes_stiffness), params.aes_stiffness)
    assert summary["thrust_mean"] == pytest.approx(float(steady.thrust_mean[0]), rel=0.02)
    for name in ("summary.yaml", "windows.csv", "power.png", "variance.png", "angles.png"):
        assert (out / name).stat().st_size > 0


def test_bad_bags_exit_2(sim_bag: Path, tmp_path: Path, capsys) -> None:
    cases = []
    cases.append((["analyze", str(tmp_path / "missing")], "does not exist"))
    truncated = tmp_path / "truncated"
    shutil.copytree(sim_bag, truncated)
    (mcap,) = truncated.glob("*.mcap")
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    cases.append((["analyze", str(truncated)], "cannot read"))
    foreign = tmp_path / "foreign"
    from test.bag.test_writer import write
    write(foreign, 10).close()
    cases.append((["analyze", str(foreign)], "missing topic"))
    nometa = tmp_path / "nometa"
    shutil.copytree(sim_bag, nometa)
    (nometa / "metadata.yaml").unlink()
    cases.append((["analyze", str(nometa)], "bag recover"))
    existing = tmp_path / "exists"
    existing.mkdir()
    cases.append((["analyze", str(sim_bag), "--out", str(existing)], "already exists"))
    cases.append((["simulate", "--frequency", "6", "--bag", str(existing)], "already exists"))
    cases.append((["bag", "recover", str(tmp_path / "missing")], "does not exist"))
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, (argv, err)
    assert existing.is_dir() and not any(existing.iterdir())          # nothing written into it


def _stats(start_s: float, kappa: float) -> PowerStats:
    return PowerStats(power_mean=1.0, power_var=1.0, power_min=0.0, power_max=2.0, a_mean=1.0, a_var=1.0,
                      b_var=1.0, ab_cov=-1.0, aes_stiffness=kappa, frequency_hz=6.0, cycles=6.0,
                      window_start_s=start_s, window_duration_s=1.0, pes_stiffness=10.5,
                      power_source=PowerSource.MODEL)


def test_installed_stiffness_is_unknown_where_it_may_have_changed_unseen() -> None:
    # Samples every 0.1 s from t = 0 (epoch 100 s); windows [100.5, 101.5] and [102, 103] at κ1 = 1,
    # [104, 105] at κ1 = 2: the gap 103-104 is unknown, the gap 101.5-102 is κ1 = 1, after 105 unknown.
    t = np.round(np.arange(0.0, 6.0, 0.1), 9)
    joined = _Joined(stamps_ns=np.round((100.0 + t) * 1e9).astype(np.int64), t=t, theta1=t, theta_s=t, rate1=t,
                     phase=t, omega=t, torque=t)
    recorded = [_stats(100.5, 1.0), _stats(102.0, 1.0), _stats(104.0, 2.0)]
    kappa, source = _installed_stiffness(joined, recorded, {}, None, Path("bag"))
    assert source == "motor/power_stats"
    expect = np.where(t < 3.05, 1.0, np.where((t > 3.95) & (t < 5.05), 2.0, np.nan))
    np.testing.assert_array_equal(np.isnan(kappa), np.isnan(expect))
    np.testing.assert_array_equal(kappa[~np.isnan(kappa)], expect[~np.isnan(expect)])


def test_undecodable_and_short_messages_are_left_out(sim_bag: Path, tmp_path: Path, capsys) -> None:
    """A copy of the bag with a truncated tail state, a JointState without efforts on motor/state and a
    truncated power window among the real ones: the analysis leaves those out and answers as before."""
    from rosbags.highlevel import AnyReader

    from fish_twin.bag.writer import BagWriter, typestore

    ts = typestore()
    short = ts.types["sensor_msgs/msg/JointState"](
        header=ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0),
                                               frame_id=""),
        name=["motor"], position=np.array([0.0]), velocity=np.array([1.0]), effort=np.zeros(0))
    copy = tmp_path / "copy"
    writer = BagWriter(copy)
    with AnyReader([sim_bag]) as reader:
        for c in reader.connections:
            writer.add_topic(c.topic, c.msgtype)
        for i, (c, t_ns, raw) in enumerate(reader.messages()):
            writer.write(c.topic, t_ns, bytes(raw))
            if i == 3000:
                writer.write("/fish/tail/joint_states", t_ns, b"\x00\x01\x00\x00cut")
                writer.write("/fish/motor/state", t_ns, bytes(ts.serialize_cdr(short, short.__msgtype__)))
                writer.write("/fish/motor/power_stats", t_ns, b"\x00\x01\x00\x00")
    writer.close()
    clean, damaged = _summaries(capsys, sim_bag, copy)
    assert damaged["power_source"] == clean["power_source"] == "twin"        # auto: no measured power recorded
    assert damaged["samples"] == clean["samples"]
    assert damaged["aes_stiffness_optimal"] == pytest.approx(clean["aes_stiffness_optimal"], rel=1e-12)
    assert clean["states_left_out"] == {} and damaged["states_left_out"] == {"short": 1, "undecodable": 1}


def test_a_damaged_chunk_is_counted_not_silently_lost(sim_bag: Path, tmp_path: Path, capsys) -> None:
    """rosbags passes over an MCAP chunk it cannot read: the analysis says how many states that cost."""
    copy = tmp_path / "damaged"
    shutil.copytree(sim_bag, copy)
    (mcap,) = copy.glob("*.mcap")
    raw = bytearray(mcap.read_bytes())
    middle = len(raw) // 2
    raw[middle:middle + 500] = bytes(b ^ 0x5A for b in raw[middle:middle + 500])
    mcap.write_bytes(bytes(raw))
    clean, damaged = _summaries(capsys, sim_bag, copy)
    lost = damaged["states_left_out"]["unreadable"]
    print(f"damaged chunk: {lost} states unreadable; samples {damaged['samples']} of {clean['samples']}; κ1* "
          f"{damaged['aes_stiffness_optimal']:.6f} against {clean['aes_stiffness_optimal']:.6f}")
    assert lost > 0 and damaged["samples"] < clean["samples"]


def test_the_twins_own_motor_state_read_as_a_measurement_gives_the_same_optimum(sim_bag: Path, capsys) -> None:
    """``--measured-topic /fish/motor/state``: the twin's P = T_m ω taken as measured, paired with B from the
    recorded commands (the drive estimated as tail_dynamics does), gives the twin analysis's κ1*."""
    capsys.readouterr()
    assert main(["analyze", str(sim_bag)]) == 0
    twin = yaml.safe_load(capsys.readouterr().out)
    assert main(["analyze", str(sim_bag), "--measured-topic", "/fish/motor/state"]) == 0
    measured = yaml.safe_load(capsys.readouterr().out)
    assert measured["power_source"] == "measured" and measured["command_topic"] == "/fish/reel/command"
    assert measured["aes_stiffness_source"] == twin["aes_stiffness_source"] == "motor/power_stats"
    print(f"κ1*: twin {twin['aes_stiffness_optimal']:.8f}, measured {measured['aes_stiffness_optimal']:.8f}")
    assert measured["aes_stiffness_optimal"] == pytest.approx(twin["aes_stiffness_optimal"], rel=1e-9)
    assert measured["variance_rigid"] == pytest.approx(twin["variance_rigid"], rel=1e-6)


@pytest.mark.parametrize("mode", ["file", "message"])
def test_a_compressed_rosbag2_bag_reads_as_the_plain_one(sim_bag: Path, tmp_path: Path, mode: str, capsys) -> None:
    """What ``ros2 bag record --compression-mode file|message --compression-format zstd`` writes (sqlite3,
    version 8; here by rosbags' writer): analyze gives the same κ1*, bag info names the compression, and the
    player's plan reads it."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.writer import CompressionFormat, CompressionMode

    from fish_twin.bag.info import bag_info
    from fish_twin.bag.playback import PlayPlan
    from fish_twin.bag.writer import typestore

    out = tmp_path / f"zstd_{mode}"
    writer = Writer(out, version=8)
    writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
    writer.open()
    with AnyReader([sim_bag]) as reader:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=typestore()) for c in reader.connections}
        for c, t_ns, raw in reader.messages():
            writer.write(conns[c.topic], t_ns, raw)
    writer.close()
    plain, compressed = _summaries(capsys, sim_bag, out)
    assert compressed["samples"] == plain["samples"]
    assert compressed["aes_stiffness_optimal"] == pytest.approx(plain["aes_stiffness_optimal"], rel=1e-12)
    info = bag_info(out)
    assert info["storage"] == "sqlite3" and info["compression"] == f"zstd ({mode})"
    plan = PlayPlan(out)
    try:
        commands = info["topics"]["/fish/reel/command"]["messages"]
        assert sum(1 for _ in plan.messages()) == plan.messages_total == commands
    finally:
        plan.close()
