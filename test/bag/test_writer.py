"""BagWriter round trips (MCAP and sqlite3, two independent readers), splitting, metadata,
crash recovery with bounded loss, and safe paths."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from fish_twin.bag.analyze import custom_data
from fish_twin.bag.errors import BagError
from fish_twin.bag.recover import recover_bag
from fish_twin.bag.writer import BagWriter, typestore


def joint_state(stamp_ns: int, value: float) -> bytes:
    ts = typestore()
    js, header, time_t = (ts.types[n] for n in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                                "builtin_interfaces/msg/Time"))
    msg = js(header=header(stamp=time_t(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=""),
             name=["aes"], position=np.array([value]), velocity=np.array([2 * value]), effort=np.zeros(0))
    return ts.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def write(path: Path, n: int, **kwargs) -> BagWriter:
    writer = BagWriter(path, custom_data={"fish_twin.aes_stiffness": "0.5"}, **kwargs)
    writer.add_topic("/fish/tail/joint_states", "sensor_msgs/msg/JointState")
    for k in range(n):
        stamp = 10**18 + k * 1_000_000
        writer.write("/fish/tail/joint_states", stamp, joint_state(stamp, k * 1e-3))
    return writer


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_roundtrip(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / "bag"
    write(bag, 2000, storage=storage).close()
    with AnyReader([bag]) as reader:
        values = [(raw_t, reader.deserialize(raw, c.msgtype)) for c, raw_t, raw in reader.messages()]
    assert custom_data([bag])["fish_twin.aes_stiffness"] == "0.5"
    assert len(values) == 2000
    for k, (log_time, msg) in enumerate(values):
        assert log_time == 10**18 + k * 1_000_000
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == log_time
        assert msg.position[0] == k * 1e-3 and msg.velocity[0] == 2 * k * 1e-3
    if storage == "mcap":           # a second, independent reader: mcap + mcap_ros2
        (mcap_file,) = bag.glob("*.mcap")
        with mcap_file.open("rb") as fh:
            decoded = list(make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
        assert len(decoded) == 2000
        assert decoded[1234].decoded_message.position[0] == 1.234


def test_split_by_duration(tmp_path: Path) -> None:
    writer = write(tmp_path / "bag", 3500, split_duration_s=1.0)
    parts = writer.close()
    assert [p.name for p in parts] == ["part_0000", "part_0001", "part_0002", "part_0003"]
    with AnyReader(parts) as reader:
        assert sum(1 for _ in reader.messages()) == 3500


def test_never_overwrites_and_refuses_unknown_types(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    with pytest.raises(BagError, match="already exists"):
        BagWriter(tmp_path / "bag")
    with pytest.raises(BagError, match="not in the ROS 2"):
        BagWriter(tmp_path / "new").add_topic("/x", "nonexistent_msgs/msg/Thing")


def test_recover_after_kill_loses_at_most_one_flush_period(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    # A writer process dies (os._exit, like SIGKILL) after 5000 messages, 1 s of data per flush.
    script = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(Path(__file__).parents[2])!r})
        from pathlib import Path
        from test.bag.test_writer import write
        write(Path({str(bag)!r}), 5000, flush_period_s=1.0)
        os._exit(9)
    """)
    subprocess.run([sys.executable, "-c", script], check=False)
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(Exception):  # noqa: B017 - any reader error: the bag is not readable as is
        AnyReader([bag]).open()
    summary = recover_bag(bag)
    assert summary["truncated"] is False or summary["truncated"] is True
    assert 4000 <= summary["messages"] <= 5000            # ≤ 1 s (1000 messages) lost
    with AnyReader([Path(summary["recovered"])]) as reader:
        stamps = [t for _, t, _ in reader.messages()]
    assert stamps == sorted(stamps) and len(stamps) == summary["messages"]
    with pytest.raises(BagError, match="already exists"):
        recover_bag(bag)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_interrupted_simulate_bag_is_closed_intact(tmp_path: Path, sig: str) -> None:
    """Ctrl-C (or SIGTERM) in the middle of `fish-twin simulate --bag` closes the bag with every
    message written so far: readable by both readers, counts as reported, exit code 130."""
    bag = tmp_path / "sim"
    proc = subprocess.Popen([sys.executable, "-m", "fish_twin.cli.main", "simulate", "--frequency", "6",
                             "--duration", "120", "--bag", str(bag)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    mcap = bag / "sim.mcap"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if mcap.exists() and mcap.stat().st_size > 2**21:     # two chunks on disk: mid-run
            break
        time.sleep(0.05)
    os.kill(proc.pid, getattr(signal, sig))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "closed intact" in err
    report = yaml.safe_load(out)
    assert report["interrupted"] is True and 0 < report["commands"] < 120_000
    with AnyReader([bag]) as reader:
        counts: dict[str, int] = {}
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    assert sum(counts.values()) == report["messages"]
    assert counts["/fish/reel/command"] == report["commands"]
    with open(mcap, "rb") as stream:
        decoded = sum(1 for _ in make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert decoded == report["messages"]
