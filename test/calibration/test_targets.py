"""Targets files: validation, the metric conventions (MODEL.md §8/§9 costs), batched runs."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from fish_twin.calibration.cv import data_units
from fish_twin.calibration.fit import CalibrationData
from fish_twin.calibration.targets import evaluate, load_targets, resolve_pes_stiffness, targets_from_mapping
from fish_twin.model.analysis import from_rest_amplitudes
from fish_twin.model.errors import TargetError
from fish_twin.model.from_rest import from_rest_batch
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.paths import config_file

PAPER = config_file("targets/paper_targets.yaml")


@pytest.fixture(scope="module")
def paper_raw() -> dict:
    return yaml.safe_load(PAPER.read_text(encoding="utf-8"))


def test_paper_targets_cost_matches_model_md_start_values(md8_params: FishParams, md9_params: FishParams) -> None:
    """MODEL.md §8 and §9 quote the suggested residual's cost at their values: 2.38 and 1.115."""
    targets = load_targets(PAPER)
    assert len(targets.items) == 25
    assert evaluate(md8_params, targets).cost == pytest.approx(2.38, abs=0.005)
    assert evaluate(md9_params, targets).cost == pytest.approx(1.115, abs=0.002)


def test_reactive_thrust_at_4hz_is_the_papers(md8_params: FishParams, md9_params: FishParams) -> None:
    """§9: the printed model gives −0.19 N at 4 Hz, κ2 = 1.31; the reactive option the paper's −0.525 N."""
    targets = load_targets(PAPER)
    i = [t.id for t in targets.items].index("thrust_4_131")
    assert evaluate(md8_params, targets).model[i] == pytest.approx(-0.19, abs=0.005)
    assert evaluate(md9_params, targets).model[i] == pytest.approx(-0.525, rel=0.01)


def test_shipped_files_reproduce_their_recorded_costs_and_held_out_errors(params: FishParams,
                                                                        morison_params: FishParams) -> None:
    """Each shipped file's provenance holds its cost and CV table; the model gives them back."""
    targets = load_targets(PAPER)
    for shipped in (params, morison_params):
        ev = evaluate(shipped, targets)
        assert ev.cost == pytest.approx(float(shipped.provenance["cost"]), rel=1e-4)
        cv = json.loads(shipped.provenance["cross_validation"])
        units = data_units(CalibrationData(targets=targets))
        start_error = float(np.sqrt(np.mean([u.error(ev.residual) ** 2 for u in units])))
        if cv["chosen_strength"] == float("inf"):           # kept at the start: its own error is the CV's
            assert start_error == pytest.approx(cv["start_error"], rel=1e-4)
        assert set(cv["held_out_errors"]) == {u.label for u in units}


def test_stock_thickness_stiffness_is_resolved(params: FishParams) -> None:
    assert resolve_pes_stiffness(params, 1.31) == pytest.approx(1.31338, rel=1e-4)   # 0.4 mm exactly
    assert resolve_pes_stiffness(params, 10.51) == pytest.approx(10.5071, rel=1e-4)  # 0.8 mm
    assert resolve_pes_stiffness(params, 5.0) == 5.0                                  # no stock thickness near


def test_from_rest_batch_on_a_common_grid_matches_per_frequency_runs(params: FishParams) -> None:
    f, k2 = [2.0, 4.0, 6.5], [0.164, 1.31, 10.51]
    run = from_rest_batch(params, f, k2, 1.0)
    amps = run.amplitudes()
    for i in range(3):
        ref = from_rest_amplitudes(params, f[i], k2[i], 1.0)
        assert amps["theta_s"][i] == pytest.approx(float(ref["amp_theta_s"][0]), rel=2e-3)
        assert amps["theta1"][i] == pytest.approx(float(ref["amp_theta1"][0]), rel=1e-3)


def test_warm_started_steady_state_is_the_same_steady_state(params: FishParams) -> None:
    cold = periodic_steady_state(params, [3.0, 6.0], [0.5, 10.51])
    near = params.replace(**{"fin_link.normal_drag_area": params.fin_link.normal_drag_area * 1.01})
    start = (np.asarray(cold.state.q2)[:, 0], np.asarray(cold.state.q2_rate)[:, 0])
    warm = periodic_steady_state(near, [3.0, 6.0], [0.5, 10.51], initial_state=start)
    ref = periodic_steady_state(near, [3.0, 6.0], [0.5, 10.51])
    assert np.max(np.abs(np.asarray(warm.state.q2) - np.asarray(ref.state.q2))) < 1e-9
    assert warm.iterations < ref.iterations


def _broken(raw: dict, index: int, **changes) -> dict:
    out = copy.deepcopy(raw)
    for key, value in changes.items():
        if value is None:
            out["items"][index].pop(key, None)
        else:
            out["items"][index][key] = value
    return out


@pytest.mark.parametrize(("changes", "message"), [
    ({"metric": "mean_power"}, "unknown metric 'mean_power'"),
    ({"f": None}, "needs the condition(s) f"),
    ({"kappa2": None}, "needs the condition(s) kappa2"),
    ({"value": "3.2 W"}, "value = '3.2 W': must be a finite number"),
    ({"value": 0}, "must be nonzero"),
    ({"weight": -1}, "must be >= 0"),
    ({"colour": "red"}, "unknown key(s) colour"),
    ({"range": "mean_over_f"}, "range 'mean_over_f' unknown"),
    ({"kappa1": None, "metric": "Eaes_max"}, "needs kappa1"),
])
def test_bad_items_are_refused_with_the_reason(paper_raw: dict, changes: dict, message: str) -> None:
    with pytest.raises(TargetError) as err:
        targets_from_mapping(_broken(paper_raw, 0, **changes), source="t.yaml")
    assert message in str(err.value)
    assert "P_mean_4_131" in str(err.value) or "items[0]" in str(err.value)


def test_bad_documents_are_refused(paper_raw: dict) -> None:
    with pytest.raises(TargetError, match="non-empty list"):
        targets_from_mapping({"items": []})
    with pytest.raises(TargetError, match="duplicate item id"):
        targets_from_mapping({"items": [paper_raw["items"][0], paper_raw["items"][0]]})
    with pytest.raises(TargetError, match="needs kappa2"):
        targets_from_mapping({"items": [{"id": "x", "metric": "amp_thetas", "range": "max_over_f", "value": 1}]})
    with pytest.raises(TargetError, match=r"not valid YAML|cannot read"):
        load_targets(Path("/nonexistent/targets.yaml"))
