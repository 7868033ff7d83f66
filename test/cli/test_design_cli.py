"""``fish-twin design``, ``schedule`` and ``profile`` end to end: files written, bad missions exit 2."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import yaml

from fish_twin.cli.main import main
from fish_twin.model.analysis import tune
from fish_twin.model.params import FishParams
from fish_twin.model.stiffness import pes_stiffness


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict | None, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, (yaml.safe_load(out) if code == 0 else None), err


def test_design_writes_the_pairs_and_the_pareto_front(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_dir = tmp_path / "design"
    code, out, err = run(capsys, "design", "--mission", "3:0.6,6:0.4", "--aes-stock-mm", "0.2:1.6:0.2",
                         "--pes-stock-mm", "0.4,0.8", "--out", str(out_dir))
    assert code == 0, err
    assert out["best"]["feasible"] is True
    assert (out_dir / "pareto.png").stat().st_size > 10_000
    with (out_dir / "pairs.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == out["pairs"] == 8 * 2          # 0.2 … 1.6 mm AES × two PES
    assert sum(r["pareto"] == "True" for r in rows) == out["pareto"] >= 1


def test_a_one_frequency_design_is_tune(capsys: pytest.CaptureFixture[str], params: FishParams) -> None:
    code, out, _ = run(capsys, "design", "--mission", "6:1", "--pes-stock-mm", "0.8")
    assert code == 0
    k2 = float(pes_stiffness(params, 0.8e-3))
    assert out["mission_aes_stiffness_optimal"]["0.8 mm"] == pytest.approx(
        tune(params, 6.0, k2).aes_stiffness_optimal, rel=1e-6)


def test_schedule_writes_a_table_firmware_can_load(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    table = tmp_path / "schedule.yaml"
    code, out, _ = run(capsys, "schedule", "--frequencies", "2:8:1", "--stock-mm", "0.3,0.6,0.9,1.2",
                       "--out", str(table))
    assert code == 0
    rows = yaml.safe_load(table.read_text(encoding="utf-8"))["schedule"]
    assert rows == out["schedule"]
    assert [r["frequency_hz"] for r in rows] == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    assert all(r["aes_stiffness_min"] <= r["aes_stiffness_optimal"] <= r["aes_stiffness_max"] for r in rows)


@pytest.mark.parametrize(("argv", "message"), [
    (["--mission", "3:0,6:0"], "sum to a positive number"),
    (["--mission", "3:0.5,-6:0.5"], "> 0 Hz"),
    (["--mission", "0:1"], "> 0 Hz"),
    (["--mission", "3:x"], "expected F:W"),
    (["--mission", "3:0.6,6:0.4", "--thrust-min", "1000"], "thrust"),
])
def test_bad_missions_exit_2_with_a_message(capsys: pytest.CaptureFixture[str], argv: list[str],
                                            message: str) -> None:
    code, _, err = run(capsys, "design", *argv, "--pes-stock-mm", "0.8")
    assert code == 2
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize("profile", ["1:2,3:4", "0:2,2:3,1:4", "0:-2"])
def test_bad_profiles_exit_2(capsys: pytest.CaptureFixture[str], profile: str) -> None:
    code, _, err = run(capsys, "profile", "--profile", profile)
    assert code == 2 and "profile" in err


def test_profile_reports_the_variable_aes_against_the_best_fixed(capsys: pytest.CaptureFixture[str],
                                                                  tmp_path: Path) -> None:
    png = tmp_path / "profile.png"
    code, out, err = run(capsys, "profile", "--profile", "0:3,3:3,4:6,7:6", "--skip", "2", "--out", str(png))
    assert code == 0, err
    assert out["offline"]["scheduled"]["power_var_w2"] < out["offline"]["best_fixed"]["power_var_w2"]
    assert out["scheduled_vs_best_fixed"]["power_var"] < 0
    assert png.stat().st_size > 10_000
