"""Calibration from bags written by ``fish-twin simulate --bag`` with known parameters."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from fish_twin.bag.errors import BagError
from fish_twin.bag.observations import bag_observation
from fish_twin.calibration.fit import CalibrationData, calibrate, parse_free
from fish_twin.calibration.observations import observation_residuals
from fish_twin.cli.main import main
from fish_twin.model.params import FishParams, load_params, params_to_mapping


def value(params: FishParams, name: str) -> float:
    section, key = name.split(".")
    return float(params_to_mapping(params)[section][key])

def write_start(tmp_path: Path, params: FishParams, factors: dict[str, float]) -> Path:
    """A start file: ``params`` with each named parameter multiplied by its factor."""
    data = params_to_mapping(params)
    for name, factor in factors.items():
        section, key = name.split(".")
        data[section][key] *= factor
    start = tmp_path / "start.yaml"
    start.write_text(yaml.safe_dump(data), encoding="utf-8")
    return start


NAMES = ("fin_link.normal_drag_area", "fin_link.added_mass_coefficient", "fin_link.com_distance",
         "transmission.reel_ratio")
FREE = ["fin_link.normal_drag_area=1e-4:0.02:log", "fin_link.added_mass_coefficient=0.5:20:log",
        "fin_link.com_distance=0.01:0.1:log", "transmission.reel_ratio=0.5:3:log"]
NAMES_FREE = [spec.split("=")[0] for spec in FREE]


PRINTED = Path(__file__).resolve().parents[2] / "config" / "fish_printed_model.yaml"


@pytest.fixture(scope="module")
def params(morison_params: FishParams) -> FishParams:
    """The printed model is the true fish here: its four parameters below are recovered from two bags.

    The morison_reactive default as the truth: ``test_the_reactive_default_is_recovered_too``.
    """
    return morison_params


@pytest.fixture(scope="module")
def bags(tmp_path_factory, params: FishParams) -> list[Path]:
    root = tmp_path_factory.mktemp("calib_bags")
    out = []
    for f in (4.0, 6.0):
        path = root / f"fish_{f:g}hz"
        assert main(["simulate", "--params", str(PRINTED), "--frequency", str(f), "--bag", str(path), "--duration", "6",
                     "--aes-thickness-mm", "0.4", "--pes-thickness-mm", "0.5"]) == 0
        out.append(path)
    return out


def test_bag_harmonics_match_the_steady_state_of_the_true_fish(bags: list[Path], params: FishParams) -> None:
    obs = tuple(bag_observation(b) for b in bags)
    assert [round(o.frequency_hz, 9) for o in obs] == [4.0, 6.0]
    assert set(obs[0].coefficients) == {"theta1", "theta_s", "power", "thrust"}
    residual, _ = observation_residuals(params, obs)
    assert abs(residual).max() < 1e-4   # relative to each signal's RMS: the live integrator vs the steady state


def test_calibration_from_bags_recovers_the_parameters(bags: list[Path], params: FishParams) -> None:
    """The bags were written with ``params`` (the true fish); the fit starts 25 % off on every parameter."""
    start = params.replace(**{name: value(params, name) * 1.25 for name in NAMES})
    obs = tuple(bag_observation(b) for b in bags)
    result = calibrate(start, parse_free(FREE, start), CalibrationData(observations=obs))
    assert result.cost_start > 1.0
    for p in result.parameters:
        assert p.value == pytest.approx(value(params, p.name), rel=0.02), p.name
        assert p.identifiable


def test_calibrate_cli_writes_a_loadable_file_with_provenance_and_never_overwrites(
        bags: list[Path], tmp_path: Path, params: FishParams, capsys) -> None:
    start = write_start(tmp_path, params, {"fin_link.normal_drag_area": 1.3})
    out = tmp_path / "fitted.yaml"
    argv = ["calibrate", "--params", str(start), "--bag", str(bags[0]), "--bag", str(bags[1]),
            "--free", "fin_link.normal_drag_area=1e-4:0.02:log", "--jobs", "1", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "cost ½Σr²" in text and "fin_link.normal_drag_area" in text and "yes" in text
    fitted = load_params(out)
    assert fitted.fin_link.normal_drag_area == pytest.approx(params.fin_link.normal_drag_area, rel=0.02)
    assert fitted.provenance["source"] == "fish-twin calibrate"
    assert str(bags[0]) in fitted.provenance["bags"]
    assert float(fitted.provenance["cost"]) < float(fitted.provenance["cost_start"])
    before = out.read_bytes()
    assert main(argv) == 2
    assert "already exists" in capsys.readouterr().err
    assert out.read_bytes() == before


def test_cross_validated_calibration_from_bags_recovers_the_parameters(
        bags: list[Path], tmp_path: Path, params: FishParams, capsys) -> None:
    """``--cv groups`` over 2-s blocks of the two bags (one group per bag), priors centred 25 % off.

    The bags are exact, so held-out blocks are predicted best without a prior: CV must choose
    λ = 0, and the final fit recovers the truth within 2 % as the fit without CV does.
    """
    start = write_start(tmp_path, params, dict.fromkeys(NAMES, 1.25))
    out = tmp_path / "cv.yaml"
    argv = ["calibrate", "--params", str(start), "--bag", str(bags[0]), "--bag", str(bags[1]),
            *(a for spec in FREE for a in ("--free", spec)), "--cv", "groups", "--bag-block-s", "2",
            "--prior-width", "0.7", "--prior-strength", "0,0.3", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "leave one group out, 2 folds over 4 units" in text
    fitted = load_params(out)
    for name in NAMES:
        assert value(fitted, name) == pytest.approx(value(params, name), rel=0.02), name
    cv = json.loads(fitted.provenance["cross_validation"])
    assert cv["chosen_strength"] == 0.0 and cv["folds"] == 2
    assert sorted(cv["held_out_errors"]) == sorted(f"{b.name}#{k}" for b in bags for k in (0, 1))
    assert cv["cv_error"]["0"] < 1e-4 < cv["cv_error"]["0.3"]     # the prior only biases exact data
    assert fitted.uncertainty is not None and fitted.uncertainty.parameters == tuple(NAMES_FREE)
    assert np.all(np.linalg.eigvalsh(fitted.uncertainty.matrix()) >= 0)


REACTIVE_FREE = ["fin_link.normal_drag_area=1e-4:0.02:log", "fin_link.added_mass_coefficient=0.5:200:log",
                 "fin_link.com_distance=0.005:0.1:log", "transmission.reel_ratio=0.5:40:log"]


def test_the_reactive_default_is_recovered_too_when_the_bounds_hold_it(tmp_path: Path,
                                                                       reactive_params: FishParams) -> None:
    """Two bags of the shipped default (morison_reactive) pin its four parameters down as well.

    With the printed model's bounds (added mass ≤ 20, reel ratio ≤ 3) the truth (37.2, 12.8) is
    out of reach: the fit ends at those bounds, flagged not identifiable, far from the truth.
    """
    truth = reactive_params
    bags = []
    for f in (4.0, 6.0):
        path = tmp_path / f"reactive_{f:g}hz"
        assert main(["simulate", "--params", str(PRINTED.parent / "fish.yaml"), "--frequency", str(f), "--bag",
                     str(path), "--duration", "6", "--aes-thickness-mm", "0.4", "--pes-thickness-mm", "0.5"]) == 0
        bags.append(path)
    obs = CalibrationData(observations=tuple(bag_observation(b) for b in bags))
    start = truth.replace(**{name: value(truth, name) * 1.25 for name in NAMES})
    result = calibrate(start, parse_free(REACTIVE_FREE, start), obs)
    assert result.cost_start > 1.0
    for p in result.parameters:
        assert p.value == pytest.approx(value(truth, p.name), rel=0.02), p.name
        assert p.identifiable, p.reasons
    narrow = calibrate(start, parse_free(FREE, start), obs)
    reel = next(p for p in narrow.parameters if p.name == "transmission.reel_ratio")
    assert reel.value == pytest.approx(3.0) and not reel.identifiable and "at upper bound" in reel.reasons
    assert narrow.cost > 1e3 * result.cost


def test_cv_over_bag_blocks_compares_directions_from_the_free_file(
        bags: list[Path], tmp_path: Path, params: FishParams, capsys) -> None:
    """``directions:`` in the free file, bags cut into 2-s blocks: exact data need every direction.

    Each fold's directions come from its own training blocks; fitting fewer than the four
    parameters leaves held-out blocks worse predicted, so CV must choose all of them.
    """
    start = write_start(tmp_path, params, dict.fromkeys(NAMES, 1.25))
    free_file = tmp_path / "free.yaml"
    free_file.write_text(yaml.safe_dump({"free": FREE, "directions": [1, 2, "all"]}), encoding="utf-8")
    out = tmp_path / "cv_k.yaml"
    argv = ["calibrate", "--params", str(start), "--bag", str(bags[0]), "--bag", str(bags[1]),
            "--free-file", str(free_file), "--cv", "groups", "--bag-block-s", "2", "--jobs", "1", "--out", str(out)]
    assert main(argv) == 0
    assert "λ=0 K=2" in capsys.readouterr().out
    fitted = load_params(out)
    cv = json.loads(fitted.provenance["cross_validation"])
    assert cv["chosen_directions"] == "all", cv["cv_error"]
    assert cv["cv_error"]["λ=0"] < 1e-4 < cv["cv_error"]["λ=0 K=2"] < cv["cv_error"]["λ=0 K=1"]
    assert fitted.provenance["fitted_directions"].startswith("all")
    for name in NAMES:
        assert value(fitted, name) == pytest.approx(value(params, name), rel=0.02), name


def test_unusable_bags_are_refused_with_the_reason(tmp_path: Path, bags: list[Path]) -> None:
    with pytest.raises(BagError, match="samples after"):
        bag_observation(bags[0], skip_s=100.0)
    with pytest.raises(BagError, match="does not exist"):
        bag_observation(tmp_path / "nothing")
