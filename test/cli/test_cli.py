"""The ``fish-twin`` command: every command end to end, and clear exit-code-2 errors."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import yaml

from fish_twin.cli.main import main
from fish_twin.model.analysis import tune
from fish_twin.model.params import FishParams

from ..conftest import CONFIG


def run(capsys, *argv: str) -> tuple[int, dict | None, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, (yaml.safe_load(out) if code == 0 else None), err


def test_simulate_with_plot(capsys, tmp_path: Path) -> None:
    png = tmp_path / "cycle.png"
    code, out, _ = run(capsys, "simulate", "--frequency", "4", "--aes-thickness-mm", "0.3",
                       "--pes-thickness-mm", "0.4", "--from-rest", "1", "--plot", str(png))
    assert code == 0
    assert out["model_convention"] == "paper"
    assert out["aes_stiffness"] == pytest.approx(0.1495, rel=1e-3)
    assert out["steady_residual"] < 1e-8
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # refuses to overwrite
    code, _, err = run(capsys, "simulate", "--frequency", "4", "--plot", str(png))
    assert code == 2 and "already exists" in err


def test_tune_matches_model(capsys, params: FishParams) -> None:
    code, out, _ = run(capsys, "tune", "--frequency", "6", "--pes-stiffness", "10.51")
    assert code == 0
    assert out["aes_stiffness_optimal"] == pytest.approx(tune(params, 6.0, 10.51).aes_stiffness_optimal,
                                                         rel=1e-12)
    code, ranged, _ = run(capsys, "tune", "--frequency", "6", "--pes-stiffness", "10.51", "--variance-max", "200")
    lo, hi = ranged["aes_stiffness_range"]
    assert lo < ranged["aes_stiffness_optimal"] < hi
    code, p2p, _ = run(capsys, "tune", "--frequency", "6", "--pes-stiffness", "10.51",
                       "--objective", "peak-to-peak", "--convention", "energy_consistent")
    assert code == 0 and p2p["objective"] == "peak-to-peak" and p2p["convention"] == "energy_consistent"


def test_map_writes_csv_and_pngs(capsys, tmp_path: Path) -> None:
    out_dir = tmp_path / "map"
    code, out, _ = run(capsys, "map", "--frequencies", "2,4", "--pes-thicknesses-mm", "0.4:0.6:0.1",
                       "--out", str(out_dir), "--quiet")
    assert code == 0
    assert out["files"][0] == "map.csv"
    rows = list(csv.DictReader((out_dir / "map.csv").open()))
    assert len(rows) == 6
    assert {"aes_stiffness_optimal", "eta_r", "phase_lag"} <= set(rows[0])
    assert (out_dir / "eta_r.png").is_file()
    code, _, err = run(capsys, "map", "--frequencies", "2", "--out", str(out_dir), "--quiet")
    assert code == 2 and "not empty" in err


def test_max_frequency(capsys) -> None:
    code, out, _ = run(capsys, "max-frequency", "--pes-thickness-mm", "0.8", "--f-high", "12")
    assert code == 0 and out["aes_frequency_hz"] > out["rigid_frequency_hz"]


@pytest.mark.parametrize("argv", [
    ["tune"],
    ["tune", "--frequency", "abc"],
    ["tune", "--frequency", "-3"],
    ["tune", "--frequency", "6", "--pes-thickness-mm", "0"],
    ["tune", "--frequency", "6", "--pes-thickness-mm", "0.4", "--pes-stiffness", "1"],
    ["map", "--frequencies", "7:1:1", "--out", "x"],
    ["simulate", "--frequency", "4", "--convention", "nonsense"],
    ["fly"],
])
def test_bad_arguments_exit_2(capsys, argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_bad_parameter_file_exit_2_without_traceback(capsys, tmp_path: Path) -> None:
    raw = yaml.safe_load((CONFIG / "fish.yaml").read_text())
    raw["fin_link"]["mass"] = -1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(raw))
    code, _, err = run(capsys, "tune", "--frequency", "6", "--params", str(bad))
    assert code == 2
    assert "fin_link.mass = -1.0: must be > 0" in err and "Traceback" not in err
    code, _, err = run(capsys, "tune", "--frequency", "6", "--params", str(tmp_path / "none.yaml"))
    assert code == 2 and "cannot read" in err


TARGETS = CONFIG / "targets" / "paper_targets.yaml"


def test_compare_prints_the_table_and_the_cost(capsys) -> None:
    assert main(["compare", "--targets", str(TARGETS), "--hydrodynamics", "morison_reactive",
                 "--params", str(CONFIG / "start" / "fish_model_md9.yaml")]) == 0
    out = capsys.readouterr().out
    assert "thrust_4_131" in out and "rel. error" in out
    cost = float(out.split("cost ½Σr² = ")[1].split()[0])
    assert cost == pytest.approx(1.115, abs=0.002)


@pytest.mark.parametrize(("item", "message"), [
    ("{id: a, metric: mean_power, f: 4, kappa2: 1.31, value: 3.2}", "unknown metric 'mean_power'"),
    ("{id: a, metric: mean_P, kappa2: 1.31, value: 3.2}", "needs the condition(s) f"),
    ("{id: a, metric: mean_P, f: 4, kappa2: 1.31, value: high}", "must be a finite number"),
])
def test_bad_targets_file_exits_2(capsys, tmp_path: Path, item: str, message: str) -> None:
    bad = tmp_path / "targets.yaml"
    bad.write_text(f"items:\n- {item}\n", encoding="utf-8")
    for argv in (["compare", "--targets", str(bad)],
                 ["calibrate", "--targets", str(bad), "--free", "fin_link.mass=0.01:0.1",
                  "--out", str(tmp_path / "o.yaml")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
    assert not (tmp_path / "o.yaml").exists()


@pytest.mark.parametrize(("free", "message"), [
    ("fin_link.wingspan=0.01:0.1", "unknown parameter"),
    ("fin_link.mass=0.1:0.01", "inverted or empty bounds"),
])
def test_bad_free_parameters_exit_2(capsys, tmp_path: Path, free: str, message: str) -> None:
    code = main(["calibrate", "--targets", str(TARGETS), "--free", free, "--out", str(tmp_path / "o.yaml")])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o.yaml").exists()
