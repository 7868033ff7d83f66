"""Cross-validation and priors (MAP): synthetic truth, splits, bad input.

The synthetic problem stands in for the fish: 10 log-scaled parameters, 20 noisy training items
that pin 4 directions down and barely see the other 6, and kept-back items of another kind that
load on those 6 (as the paper's kept-back numbers load on what its 25 targets leave loose).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from fish_twin.calibration.cv import Unit, cross_validate, data_units, make_splits, parse_cv
from fish_twin.calibration.fit import CalibrationData, fit_problem
from fish_twin.calibration.free import FreeParameter
from fish_twin.calibration.prior import Prior, parse_prior, parse_strengths
from fish_twin.calibration.targets import load_targets
from fish_twin.cli.main import main
from fish_twin.model.errors import CalibrationError
from fish_twin.paths import config_file

N, STRONG, M, NOISE = 10, 4, 20, 0.03


class Synthetic:
    """y_i = a_iᵀθ + 0.1 sin(b_iᵀθ), θ = ln x; residual = model − observed (ln units)."""

    def __init__(self, free: tuple[FreeParameter, ...], a: np.ndarray, b: np.ndarray, y: np.ndarray) -> None:
        self.free, self.a, self.b, self.y = free, a, b, y

    def model(self, theta: np.ndarray) -> np.ndarray:
        return np.asarray(self.a @ theta + 0.1 * np.sin(self.b @ theta))

    def theta(self, u: np.ndarray) -> np.ndarray:
        return np.array([math.log(float(p.value(ui))) for p, ui in zip(self.free, u, strict=True)])

    def __call__(self, u: np.ndarray, warm: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        return self.model(self.theta(u)) - self.y, {}


@pytest.fixture(scope="module")
def world() -> dict[str, Any]:
    rng = np.random.default_rng(7)
    truth = rng.normal(0.0, 1.0, N)
    free = tuple(FreeParameter(f"p.x{j}", math.exp(t - 3.0), math.exp(t + 3.0), log=True)
                 for j, t in enumerate(truth))
    scale = np.r_[np.ones(STRONG), np.full(N - STRONG, 0.05)]
    a = rng.normal(0.0, 1.0, (M, N)) * scale
    b = rng.normal(0.0, 0.3, (M, N)) * scale
    y = a @ truth + 0.1 * np.sin(b @ truth) + rng.normal(0.0, NOISE, M)
    train = Synthetic(free, a, b, y)
    # Kept-back items of another kind: they load on the loosely pinned parameters.
    a_k = rng.normal(0.0, 1.0, (30, N)) * np.r_[np.full(STRONG, 0.3), np.full(N - STRONG, 0.5)]
    kept = Synthetic(free, a_k, np.zeros_like(a_k), a_k @ truth)
    start = truth + np.r_[rng.choice([-0.3, 0.3], STRONG), rng.normal(0.0, 0.02, N - STRONG)]
    u0 = np.array([p.coordinate(math.exp(t)) for p, t in zip(free, start, strict=True)])
    prior = parse_prior({"width": 0.7}, free, [math.exp(t) for t in start])
    units = [Unit(f"item{i}", f"g{i % 5}", (i,), (1.0,)) for i in range(M)]
    return {"truth": truth, "free": free, "train": train, "kept": kept, "u0": u0, "prior": prior, "units": units}


def kept_back_rms(w: dict[str, Any], u: np.ndarray) -> float:
    r, _ = w["kept"](u)
    return float(np.sqrt(np.mean(r * r)))


def test_cv_regularised_fit_predicts_kept_back_items_better_and_keeps_the_rest_at_the_prior(world) -> None:
    w = world
    folds = make_splits(w["units"], 5, seed=0)
    cv = cross_validate(w["train"], w["u0"], w["units"], folds, M, prior=w["prior"],
                        strengths=(0.0, 0.03, 0.3, 3.0, math.inf))
    best = cv.best
    # The start (no fit) is the baseline, and λ = ∞ reproduces it exactly.
    r0, _ = w["train"](w["u0"])
    assert cv.start is not None and cv.start.cv_error == pytest.approx(float(np.sqrt(np.mean(r0 * r0))), rel=1e-12)
    assert cv.scores[-1].strength == math.inf and cv.scores[-1].cv_error == pytest.approx(cv.start.cv_error)
    assert best.cv_error < 0.5 * cv.start.cv_error           # the strong directions start 0.3 off: fitting helps
    kept = fit_problem(w["train"], w["u0"], prior=w["prior"].with_strength(math.inf))
    assert np.array_equal(kept.u, w["u0"]) and all(p.kept_at_prior for p in kept.parameters)
    assert best.strength > 0, [(s.strength, s.cv_error) for s in cv.scores]
    plain = next(s for s in cv.scores if s.strength == 0.0)
    assert best.cv_error < plain.cv_error
    assert all(s.train_error <= s.cv_error for s in cv.scores)      # held out is harder than fitted

    unreg = fit_problem(w["train"], w["u0"])
    reg = fit_problem(w["train"], w["u0"], prior=w["prior"].with_strength(best.strength))
    ratio = kept_back_rms(w, reg.u) / kept_back_rms(w, unreg.u)
    assert ratio < 0.6, (kept_back_rms(w, reg.u), kept_back_rms(w, unreg.u))

    # The identifiable combinations: the training Jacobian's leading right-singular vectors.
    a_eff = w["train"].a
    _, sv, vt = np.linalg.svd(a_eff, full_matrices=False)
    theta = w["train"].theta(reg.u)
    for k in range(STRONG):
        assert sv[k] > 5 * sv[STRONG]
        assert abs(vt[k] @ (theta - w["truth"])) < 0.05, k          # within 5 % of the combination
    shares = np.array([p.data_share for p in reg.parameters])
    assert np.all(shares[:STRONG] > 0.5) and not any(p.kept_at_prior for p in reg.parameters[:STRONG])
    assert all(p.kept_at_prior for p in reg.parameters[STRONG:]), shares
    assert not any(p.kept_at_prior for p in unreg.parameters)      # no prior: nothing is kept
    # The posterior covariance is the prior's in the kept directions (ln units, width 0.7, λ).
    sigma_kept = np.sqrt(np.diag(reg.covariance))[STRONG:]
    assert np.all(sigma_kept < 0.7 / math.sqrt(best.strength) * 1.5)


def test_the_difference_from_the_start_carries_its_standard_error(world) -> None:
    """Δ MSE = mean(e² − e_start²) over units with std/√n: a clear gain is many SE below 0, none is 0 ± 0."""
    w = world
    cv = cross_validate(w["train"], w["u0"], w["units"], make_splits(w["units"], 5, seed=0), M, prior=w["prior"],
                        strengths=(0.0, 3.0, math.inf))
    assert cv.start is not None
    for s in cv.scores:
        d = np.square(s.unit_errors) - np.square(cv.start.unit_errors)
        mean, se = s.versus(cv.start)
        assert mean == pytest.approx(float(np.mean(d)), abs=1e-15)
        assert se == pytest.approx(float(np.std(d, ddof=1)) / math.sqrt(M), rel=1e-12)
        assert mean == pytest.approx(s.cv_error ** 2 - cv.start.cv_error ** 2, abs=1e-12)
    keep = next(s for s in cv.scores if math.isinf(s.strength))
    assert keep.versus(cv.start) == (0.0, 0.0)
    mean, se = cv.best.versus(cv.start)
    assert mean < -3.0 * se < 0.0, (mean, se)      # the strong directions start 0.3 off: fitting helps, clearly
    summary = cv.summary()["mse_minus_start"]
    assert summary["inf"] == [0.0, 0.0] and summary["3"] == [round(v, 6) for v in cv.scores[1].versus(cv.start)]


def test_prior_residuals_are_zero_at_the_centre_and_scale_with_the_width(world) -> None:
    prior: Prior = world["prior"].with_strength(4.0)
    u_c = np.array([p.coordinate(c) for p, c in zip(prior.free, prior.centres, strict=True)])
    assert np.allclose(prior.residuals(u_c), 0.0, atol=1e-12)
    p0 = prior.free[0]
    u = u_c.copy()
    u[0] = p0.coordinate(prior.centres[0] * math.exp(0.7))          # 1 width away in ln
    assert prior.residuals(u)[0] == pytest.approx(2.0)              # √λ · 1
    num = np.array([(prior.residuals(u + 1e-7 * e) - prior.residuals(u)) / 1e-7 for e in np.eye(N)]).T
    assert np.allclose(prior.jacobian(u), num, rtol=1e-5, atol=1e-6)


def test_splits_are_deterministic_disjoint_and_cover_every_unit() -> None:
    targets = load_targets(config_file("targets/paper_targets.yaml"))
    units = data_units(CalibrationData(targets=targets))
    assert len(units) == sum(1 for t in targets.items if t.weight > 0)
    for scheme in (5, 3, "groups"):
        a, b = make_splits(units, scheme, seed=0), make_splits(units, scheme, seed=0)
        assert a == b
        held = [i for f in a for i in f.held_out]
        assert sorted(held) == list(range(len(units)))              # disjoint, and every unit once
    assert make_splits(units, 5, seed=1) != make_splits(units, 5, seed=0)
    groups = make_splits(units, "groups")
    assert [f.name for f in groups] == sorted({t.group for t in targets.items})
    assert len(groups) == 6
    for f in groups:
        assert {units[i].group for i in f.held_out} == {f.name}
    sizes = [len(f.held_out) for f in make_splits(units, 5)]
    assert max(sizes) - min(sizes) <= 1


@pytest.mark.parametrize("raw", ["1", "0", "-3", "five", "2.5"])
def test_bad_cv_is_refused(raw: str) -> None:
    with pytest.raises(CalibrationError, match="--cv"):
        parse_cv(raw)


def test_too_many_folds_or_one_group_is_refused() -> None:
    units = [Unit(f"u{i}", "same", (i,), (1.0,)) for i in range(4)]
    with pytest.raises(CalibrationError, match="more folds than"):
        make_splits(units, 5)
    with pytest.raises(CalibrationError, match="need at least 2"):
        make_splits(units, "groups")


@pytest.mark.parametrize(("prior", "message"), [
    ({"width": 0}, "must be a finite number > 0"),
    ({"width": -0.5}, "must be a finite number > 0"),
    ({"widths": {"fin_link.mass": 0.0}}, "must be a finite number > 0"),
    ({"centres": {"fin_link.mass": 5.0}}, "outside the bounds"),
    ({"centres": {"fin_link.colour": 1.0}}, "is not a free parameter"),
    ({"spread": 1.0}, "unknown key"),
    ({"strengths": [-1.0]}, "not a number >= 0"),
])
def test_bad_prior_exits_2_with_a_message(tmp_path: Path, capsys, prior: dict[str, Any], message: str) -> None:
    free_file = tmp_path / "free.yaml"
    free_file.write_text(yaml.safe_dump({"free": ["fin_link.mass=1e-3:0.2:log",
                                                  "fin_link.normal_drag_area=1e-5:0.05:log"],
                                         "prior": prior}))
    argv = ["calibrate", "--targets", str(config_file("targets/paper_targets.yaml")), "--free-file", str(free_file),
            "--cv", "groups", "--out", str(tmp_path / "out.yaml")]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out.yaml").exists()


@pytest.mark.parametrize(("extra", "message"), [
    (["--cv", "1"], "K must be >= 2"),
    (["--cv", "sometimes"], "expected an integer K >= 2"),
    (["--prior-width", "0.7", "--prior-strength", "0,1"], "several strengths need --cv"),
    (["--prior-strength", "1"], "needs a prior"),
    (["--prior-width", "0", "--cv", "3"], "must be a finite number > 0"),
])
def test_bad_cv_options_exit_2_with_a_message(tmp_path: Path, capsys, extra: list[str], message: str) -> None:
    argv = ["calibrate", "--targets", str(config_file("targets/paper_targets.yaml")),
            "--free", "fin_link.mass=1e-3:0.2:log", *extra, "--out", str(tmp_path / "out.yaml")]
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_strengths_parse_sorted_and_unique() -> None:
    assert parse_strengths("3, 0,0.3,3") == (0.0, 0.3, 3.0)
    with pytest.raises(CalibrationError):
        parse_strengths("")


@pytest.mark.parametrize(("free", "extra", "warned"), [
    (["fin_link.mass=3e-3:0.1:log", "fin_link.added_mass_coefficient=0.1:200:log"], [], True),  # collinear pair
    (["fin_link.com_distance=0.005:0.12:log"], [], False),                                     # pinned down
    (["fin_link.mass=3e-3:0.1:log", "fin_link.added_mass_coefficient=0.1:200:log"],
     ["--prior-width", "0.7", "--prior-strength", "3"], False),                                # a prior holds them
])
def test_a_plain_fit_of_unidentifiable_parameters_warns_that_nothing_checked_its_prediction(
        tmp_path: Path, capsys, free: list[str], extra: list[str], warned: bool) -> None:
    argv = ["calibrate", "--targets", str(config_file("targets/paper_targets.yaml")),
            "--params", str(config_file("start/fish_model_md9.yaml")), *[f"--free={f}" for f in free], *extra,
            "--max-evaluations", "3", "--out", str(tmp_path / "out.yaml")]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert ("not identifiable by these data" in err) is warned, err
    if warned:
        assert "WARNING: 2 of 2 fitted parameters" in err and "run it again with --cv groups" in err
