"""``fish-twin bag info``: topics, types, counts, rates, QoS and our metadata, without rosbag2."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from fish_twin.bag.info import bag_info
from fish_twin.bag.writer import BagWriter
from fish_twin.cli.main import main

from .test_playback import T0_NS, _float64, write_small_bag


def test_info_of_a_bag(tmp_path: Path) -> None:
    info = bag_info(write_small_bag(tmp_path / "bag"))
    assert info["storage"] == "mcap" and info["parts"] == 1
    assert info["duration_s"] == pytest.approx(1.99, abs=1e-6)
    assert info["messages"] == 220 + 100 + 100
    commands = info["topics"]["/fish/reel/command"]
    assert commands["type"] == "sensor_msgs/msg/JointState" and commands["messages"] == 220
    assert commands["rate_hz"] == pytest.approx(220 / 1.99, abs=1e-3)
    assert info["topics"]["/fish/motor/power_stats"] == {"type": "std_msgs/msg/Float64MultiArray", "messages": 0,
                                                         "rate_hz": 0.0,
                                                         "offered_qos": ["reliable, transient_local, depth 1"]}
    assert info["fish_twin"] is None                     # not one of ours


def test_info_of_our_bag_and_by_the_cli(tmp_path: Path, capsys) -> None:
    path = tmp_path / "ours"
    writer = BagWriter(path, storage="sqlite3", custom_data={"fish_twin.aes_stiffness": "0.5",
                                                              "fish_twin.namespace": "/fish",
                                                              "fish_twin.fish_params": "model: {}\n"})
    writer.add_topic("/fish/motor/power", "std_msgs/msg/Float64")
    for k in range(10):
        writer.write("/fish/motor/power", T0_NS + k * 10**8, _float64(k))
    writer.close()
    assert main(["bag", "info", str(path)]) == 0
    info = yaml.safe_load(capsys.readouterr().out)
    assert info["storage"] == "sqlite3" and info["messages"] == 10
    assert info["topics"]["/fish/motor/power"]["rate_hz"] == pytest.approx(10 / 0.9, abs=1e-3)
    assert info["fish_twin"] == {"aes_stiffness": "0.5", "namespace": "/fish", "stored_files": ["fish_params"]}


def test_info_of_no_bag_exits_2(tmp_path: Path, capsys) -> None:
    assert main(["bag", "info", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
