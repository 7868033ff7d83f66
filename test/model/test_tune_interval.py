"""Intervals of κ1*, its thickness and f_max from a parameter covariance (model/uncertainty, tune_interval)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from fish_twin.cli.main import main
from fish_twin.model.analysis import tune
from fish_twin.model.errors import ParameterError
from fish_twin.model.params import FishParams, load_params, params_from_mapping, params_to_mapping
from fish_twin.model.stiffness import aes_thickness, pes_stiffness
from fish_twin.model.tune_interval import tune_intervals
from fish_twin.model.uncertainty import ParameterUncertainty, propagate

F, D2 = 6.0, 0.5e-3
NAMES = ("fin_link.normal_drag_area", "fin_link.added_mass_coefficient")


def with_cov(params: FishParams, cov: list[list[float]]) -> FishParams:
    return dataclasses.replace(params, uncertainty=ParameterUncertainty(
        NAMES, (True, True), tuple(tuple(r) for r in cov)))


def ln_kstar(params: FishParams, k2: float) -> float:
    return math.log(tune(params, F, k2).aes_stiffness_optimal)


def test_sigma_points_agree_with_linear_propagation_of_a_correlated_covariance(params: FishParams) -> None:
    k2 = float(pes_stiffness(params, D2))
    cov = np.array([[0.04**2, 0.5 * 0.04 * 0.03], [0.5 * 0.04 * 0.03, 0.03**2]])   # ln units, ρ = 0.5
    p = with_cov(params, cov.tolist())
    # The gradient of ln κ1* in ln x by central differences, independent of the sigma points.
    grad = []
    for name in NAMES:
        section, key = name.split(".")
        x = float(params_to_mapping(params)[section][key])
        up = ln_kstar(params.replace(**{name: x * math.exp(1e-3)}), k2)
        down = ln_kstar(params.replace(**{name: x * math.exp(-1e-3)}), k2)
        grad.append((up - down) / 2e-3)
    g = np.array(grad)
    assert np.all(np.abs(g) > 1e-3)                        # both parameters move κ1*
    sigma_linear = math.sqrt(g @ cov @ g)
    out = propagate(p, lambda q: {"k": tune(q, F, k2).aes_stiffness_optimal})["k"]
    assert out.log_scale and out.evaluations == 5           # centre + 2 directions × 2 sides
    assert out.sigma / out.value == pytest.approx(sigma_linear, rel=0.03)
    assert out.low == pytest.approx(out.value * math.exp(-1.96 * sigma_linear), rel=0.01)
    assert out.low < out.value < out.high


def test_no_spread_gives_a_point_and_variances_add(params: FishParams) -> None:
    k2 = float(pes_stiffness(params, D2))
    one = lambda q: {"k": tune(q, F, k2).aes_stiffness_optimal}  # noqa: E731
    zero = propagate(with_cov(params, [[0.0, 0.0], [0.0, 0.0]]), one)["k"]
    assert zero.sigma == 0.0 and zero.low == zero.high == zero.value
    s1 = propagate(with_cov(params, [[0.05**2, 0.0], [0.0, 0.0]]), one)["k"].sigma
    s2 = propagate(with_cov(params, [[0.0, 0.0], [0.0, 0.05**2]]), one)["k"].sigma
    both = propagate(with_cov(params, [[0.05**2, 0.0], [0.0, 0.05**2]]), one)["k"].sigma
    assert both == pytest.approx(math.hypot(s1, s2), rel=1e-9)


def test_tune_intervals_report_stock_range_and_max_frequency(params: FishParams) -> None:
    k2 = float(pes_stiffness(params, D2))
    out = tune_intervals(with_cov(params, [[0.3**2, 0.0], [0.0, 0.3**2]]), F, k2)
    k = out["aes_stiffness_optimal"]
    d = out["aes_thickness_optimal_mm"]
    assert k["low_95"] < k["value"] < k["high_95"]
    # κ ∝ d³ (M19): the thickness's relative spread is a third of the stiffness's.
    assert d["sigma"] / d["value"] == pytest.approx(k["sigma"] / k["value"] / 3.0, rel=0.02)
    lo, hi = out["stock_thickness_mm_range"]
    assert lo <= round(d["value"], 1) <= hi and lo < hi
    assert out["max_frequency_hz"]["low_95"] <= out["max_frequency_hz"]["value"] <= out["max_frequency_hz"]["high_95"]
    assert out["determined"] and "warning" not in out


def test_an_interval_the_covariance_does_not_determine_says_so_and_keeps_the_stock_inside_the_bounds(
        params: FishParams, tmp_path: Path, capsys) -> None:
    # 1σ of a factor 20 in both parameters (a plain fit of unpinned ones has tens of e-folds).
    # One sigma point has no steady state at 4.5 Hz (f_max's grid): it is taken shorter, not fatal.
    k2 = float(pes_stiffness(params, D2))
    wide = with_cov(params, [[3.0**2, 0.0], [0.0, 3.0**2]])
    out = tune_intervals(wide, F, k2)
    k = out["aes_stiffness_optimal"]
    assert k["sigma"] / k["value"] > 1.0 and not out["determined"]
    assert "not determined" in out["warning"] and all(f"{n} (1σ a factor 20)" in out["warning"] for n in NAMES)
    # The stock range stays inside the κ1 bounds at the centre (M17–M19), whatever the interval.
    r = tune(params, F, k2)
    lo, hi = out["stock_thickness_mm_range"]
    assert d_in_mm(r.aes_stiffness_min, params) <= lo <= hi <= d_in_mm(r.aes_stiffness_max, params)
    assert d_in_mm(k["low_95"], params) < lo and d_in_mm(k["high_95"], params) > hi   # clipped, both sides
    # The CLI says so on stderr.
    path = tmp_path / "wide.yaml"
    path.write_text(yaml.safe_dump(params_to_mapping(wide)), encoding="utf-8")
    assert main(["tune", "--frequency", "6", "--pes-thickness-mm", "0.5", "--interval", "--no-max-frequency",
                 "--params", str(path)]) == 0
    assert "WARNING: interval not determined" in capsys.readouterr().err


def d_in_mm(stiffness: float, params: FishParams) -> float:
    return float(aes_thickness(params, stiffness)) * 1e3


def test_uncertainty_section_round_trips_and_bad_ones_are_refused(params: FishParams, md8_params: FishParams) -> None:
    p = with_cov(params, [[0.01, 0.002], [0.002, 0.04]])
    data = params_to_mapping(p)
    again = params_from_mapping(yaml.safe_load(yaml.safe_dump(data)))
    assert again.uncertainty == p.uncertainty
    bad = [({"parameters": list(NAMES), "log": [True, True], "covariance": [[0.01, 0.0], [0.002, 0.04]]},
            "not symmetric"),
           ({"parameters": list(NAMES), "log": [True, True], "covariance": [[0.01, 0.05], [0.05, 0.04]]},
            "not positive semi-definite"),
           ({"parameters": ["fin_link.colour", NAMES[1]], "log": [True, True],
             "covariance": [[0.01, 0.0], [0.0, 0.04]]}, "is not a parameter"),
           ({"parameters": list(NAMES), "log": [True], "covariance": [[0.01, 0.0], [0.0, 0.04]]}, "log")]
    for section, message in bad:
        with pytest.raises(ParameterError, match=message):
            params_from_mapping({**data, "uncertainty": section})
    assert md8_params.uncertainty is None                   # a start file has none
    with pytest.raises(ParameterError, match="no uncertainty section"):
        propagate(md8_params, lambda q: {"k": 1.0})


def test_tune_interval_cli_refuses_a_file_without_covariance(capsys) -> None:
    assert main(["tune", "--frequency", "6", "--interval", "--params",
                 str(Path(__file__).resolve().parents[2] / "config" / "start" / "fish_model_md8.yaml")]) == 2
    assert "no uncertainty section" in capsys.readouterr().err


def test_shipped_default_carries_its_covariance() -> None:
    shipped = load_params(Path(__file__).resolve().parents[2] / "config" / "fish.yaml")
    assert shipped.uncertainty is not None
    assert np.all(np.linalg.eigvalsh(shipped.uncertainty.matrix()) >= -1e-12)
