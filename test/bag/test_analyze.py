"""simulate --bag → analyze reproduces the offline tune; bad bags and paths give exit code 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from fish_twin.cli.main import main
from fish_twin.model.analysis import cycle_metrics, tune
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory) -> Path:
    bag = tmp_path_factory.mktemp("sim") / "bag"
    assert main(["simulate", "--frequency", "6", "--bag", str(bag), "--duration", "8"]) == 0
    return bag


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
