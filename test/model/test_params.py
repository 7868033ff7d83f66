"""Parameter files: the defaults of MODEL.md §8, and clear errors for every kind of bad file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from fish_twin.model.errors import ParameterError
from fish_twin.model.params import (
    ChordLength,
    FishParams,
    Hydrodynamics,
    ModelConvention,
    load_params,
    params_from_mapping,
    params_to_mapping,
)

from ..conftest import CONFIG


def _cv(p: FishParams) -> dict:
    cv = json.loads(p.provenance["cross_validation"])
    cv["best"] = cv["cv_error"][f"{cv['chosen_strength']:g}"]
    return cv


def test_shipped_default_is_the_variant_with_the_lowest_cv_error(params: FishParams, md9_params: FishParams,
                                                                 morison_params: FishParams,
                                                                 md8_params: FishParams) -> None:
    """config/fish.yaml: morison_reactive from MODEL.md §9, chosen by held-out error (issue 12); the
    printed model ships as config/fish_printed_model.yaml. Paper Table 1 values untouched."""
    assert params.model.hydrodynamics is Hydrodynamics.MORISON_REACTIVE and params.model == md9_params.model
    assert morison_params.model == md8_params.model
    for shipped, start in ((params, md9_params), (morison_params, md8_params)):
        for section in ("spine", "motor", "fluid"):
            assert getattr(shipped, section) == getattr(start, section)
        assert shipped.provenance["source"] == "fish-twin calibrate" and shipped.uncertainty is not None
    default, printed = _cv(params), _cv(morison_params)
    assert default["scheme"] == "leave one group out" and default["folds"] == 6
    assert default["best"] < printed["best"] and default["best"] < printed["start_error"]
    assert default["best"] <= default["start_error"] + 1e-12


def test_start_values_are_model_md_section_8(md8_params: FishParams) -> None:
    params = md8_params
    assert params.model.model_convention is ModelConvention.PAPER
    assert params.model.chord_length is ChordLength.CONSTANT
    assert params.model.hydrodynamics is Hydrodynamics.MORISON
    assert params.transmission.eccentric_ratio == 0.5821
    assert params.transmission.reel_ratio == 1.02119
    assert params.fin_link.total_mass == pytest.approx(0.13797, rel=1e-4)
    lumped = params.aes_link.inertia + params.aes_link.total_mass * params.aes_link.com_distance**2
    assert lumped == pytest.approx(1.7395e-3, rel=2e-4)
    assert params.transmission.drive_inertia == pytest.approx(5.49e-6 + 2.03e-6 + 4.61e-5)


def test_reactive_file_loads(reactive_params: FishParams) -> None:
    assert reactive_params.model.hydrodynamics is Hydrodynamics.MORISON_REACTIVE
    assert reactive_params.reactive.gauss_points == 4


def test_roundtrip_through_mapping(params: FishParams) -> None:
    again = params_from_mapping(params_to_mapping(params))
    assert params_to_mapping(again) == params_to_mapping(params)


def _raw() -> dict:
    return yaml.safe_load((CONFIG / "fish.yaml").read_text())


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["fin_link"].pop("mass"), "fin_link: missing key(s) mass"),
        (lambda d: d["fin_link"].update(masss=1.0), "unknown key(s) masss"),
        (lambda d: d["fin_link"].update(mass="heavy"), "fin_link.mass = 'heavy': must be a number"),
        (lambda d: d["fin_link"].update(mass=True), "fin_link.mass = True: must be a number"),
        (lambda d: d["fin_link"].update(mass=-0.1), "fin_link.mass = -0.1: must be > 0"),
        (lambda d: d["aes_link"].update(com_distance=-1.0), "aes_link.com_distance = -1.0: must be > 0"),
        (lambda d: d["spine"].update(aes_thickness=0.0), "spine.aes_thickness = 0.0: must be > 0"),
        (lambda d: d["spine"].update(pes_thickness=-1e-4), "spine.pes_thickness = -0.0001: must be > 0"),
        (lambda d: d["transmission"].update(eccentric_ratio=1.2), "eccentric_ratio = 1.2: must be < 1"),
        (lambda d: d["model"].update(model_convention="papers"), "must be one of paper, energy_consistent"),
        (lambda d: d["reactive"].update(gauss_points=2.5), "gauss_points = 2.5: must be an integer"),
        (lambda d: d["spine"].update(youngs_modulus="197.0e9"), "write e.g. 1.97e+11"),
        (lambda d: d["fluid"].update(density=float("nan")), "density = nan: must be finite"),
        (lambda d: d.pop("motor"), "missing section(s) motor"),
        (lambda d: d.update(extras={}), "unknown section(s) extras"),
    ],
)
def test_bad_values_name_key_and_value(edit, message: str) -> None:
    raw = _raw()
    edit(raw)
    with pytest.raises(ParameterError, match=None) as err:
        params_from_mapping(raw, source="bad.yaml")
    assert message in str(err.value)
    assert str(err.value).startswith("bad.yaml")


def test_unreadable_and_invalid_files(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="cannot read"):
        load_params(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("spine: [unclosed\n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_params(bad)
    bad.write_text("- just\n- a list\n")
    with pytest.raises(ParameterError, match="mapping of sections"):
        load_params(bad)


def test_replace_validates_and_keeps_original(params: FishParams) -> None:
    thicker = params.replace(**{"spine.aes_thickness": 0.5e-3})
    assert thicker.spine.aes_thickness == 0.5e-3
    assert params.spine.aes_thickness == 0.4e-3
    with pytest.raises(ParameterError, match="must be > 0"):
        params.replace(**{"spine.aes_thickness": -1.0})
    with pytest.raises(ParameterError, match="unknown parameter"):
        params.replace(**{"spine.nonsense": 1.0})
