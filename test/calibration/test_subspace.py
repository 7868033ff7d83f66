"""Fitting only the directions the data pin down (``--directions``): synthetic truth, geometry, bad input.

The synthetic problem is test_cv's: 10 log-scaled parameters, 20 noisy items that pin 4
directions down and barely see the other 6, and kept-back items that load on those 6.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from fish_twin.calibration.cv import cross_validate, make_splits
from fish_twin.calibration.fit import fit_problem
from fish_twin.calibration.subspace import Subspace, parse_directions
from fish_twin.cli.main import main
from fish_twin.model.errors import CalibrationError
from fish_twin.paths import config_file

from .test_cv import STRONG, M, N, kept_back_rms, world  # noqa: F401  (world is a fixture)


def test_cv_picks_the_pinned_directions_and_predicts_kept_back_items_better(world) -> None:  # noqa: F811
    w = world
    folds = make_splits(w["units"], 5, seed=0)
    cv = cross_validate(w["train"], w["u0"], w["units"], folds, M, prior=None, strengths=(0.0,),
                        directions=(1, 2, 3, 4, 6, 8, None))
    by_k = {s.directions: s for s in cv.scores}
    best = cv.best
    assert best.directions == STRONG, [(s.label, s.cv_error) for s in cv.scores]
    assert best.cv_error < by_k[None].cv_error                  # fewer directions predict held-out items better
    assert by_k[1].cv_error > best.cv_error                     # one direction is too few: 4 are pinned
    assert cv.start is not None and best.cv_error < 0.5 * cv.start.cv_error
    # Unit weights: the folds' validation costs ½Σr² add up to ½ M (CV rms)².
    assert sum(best.validation_cost) == pytest.approx(0.5 * M * best.cv_error ** 2, rel=1e-9)
    assert len(best.train_cost) == len(folds) and all(t >= 0 for t in best.train_cost)

    unreg = fit_problem(w["train"], w["u0"])
    sub = fit_problem(w["train"], w["u0"], directions=STRONG)
    ratio = kept_back_rms(w, sub.u) / kept_back_rms(w, unreg.u)
    assert ratio < 0.3, (kept_back_rms(w, sub.u), kept_back_rms(w, unreg.u))
    # The identifiable combinations (the training Jacobian's leading right-singular vectors) within 5 %.
    vt = np.linalg.svd(w["train"].a, full_matrices=False)[2]
    theta = w["train"].theta(sub.u)
    for k in range(STRONG):
        assert abs(vt[k] @ (theta - w["truth"])) < 0.05, k
    # The rest is reported kept at the start (its prior): the loosely seen parameters.
    assert sub.subspace is not None and sub.subspace.rank == STRONG
    shares = np.array([p.data_share for p in sub.parameters])
    assert np.all(shares[:STRONG] > 0.5) and not any(p.kept_at_prior for p in sub.parameters[:STRONG])
    assert all(p.kept_at_prior for p in sub.parameters[STRONG:]), shares
    assert shares.sum() == pytest.approx(STRONG)                # a K-dimensional projector's trace
    # Covariance (ln units): the whitening width (0.7) in every kept direction, the data's (small) in the fitted ones.
    v = sub.subspace.vectors
    whitened = sub.covariance / 0.49
    kept = np.linalg.svd(v, full_matrices=True)[2][STRONG:]           # an orthonormal basis of the kept directions
    assert np.allclose(kept @ whitened @ kept.T, np.eye(N - STRONG), atol=1e-9)
    assert np.all(np.linalg.eigvalsh(v @ whitened @ v.T) < 0.01)      # pinned to ≪ one width
    assert np.all(np.linalg.eigvalsh(sub.covariance) > 0)


def test_the_fit_moves_only_along_the_fitted_directions(world) -> None:  # noqa: F811
    w = world
    free = w["train"].free
    widths = np.full(N, 0.7)
    out = fit_problem(w["train"], w["u0"], directions=2)
    assert out.subspace is not None
    vec = out.subspace.vectors
    assert np.allclose(vec @ vec.T, np.eye(2), atol=1e-12)     # orthonormal whitened directions
    dg = (w["train"].theta(out.u) - w["train"].theta(w["u0"])) / widths
    assert np.linalg.norm(dg) > 1e-3                            # it moved ...
    assert np.linalg.norm(dg - vec.T @ (vec @ dg)) < 1e-9 * max(1.0, float(np.linalg.norm(dg)))  # ... in the span
    # The directions are the start Jacobian's leading whitened right-singular vectors.
    jac = np.stack([(w["train"](w["u0"] + 1e-7 * e)[0] - w["train"](w["u0"])[0]) / 1e-7 for e in np.eye(N)], 1)
    ref = Subspace.at_start(jac, free, widths, w["u0"], 2)
    assert np.allclose(np.abs(np.sum(ref.vectors * vec, axis=1)), 1.0, atol=1e-5)
    # K = n is the plain fit.
    full = fit_problem(w["train"], w["u0"], directions=N)
    plain = fit_problem(w["train"], w["u0"])
    assert full.subspace is None and np.array_equal(full.u, plain.u)


def test_directions_parse_sorted_unique_with_all_last() -> None:
    assert parse_directions("3, 1,all,3", 10) == (1, 3, None)
    assert parse_directions([2, 10], 10) == (2, None)            # K = n is every parameter
    for bad, message in [("0", "must be 1..10"), ("11", "must be 1..10"), ("two", "is not an integer"),
                         ("1.5", "is not an integer"), ("", "empty"), ([True], "is not an integer")]:
        with pytest.raises(CalibrationError, match=message):
            parse_directions(bad, 10)


@pytest.mark.parametrize(("extra", "message"), [
    (["--directions", "0"], "must be 1..2"),
    (["--directions", "3"], "must be 1..2"),
    (["--directions", "one"], "is not an integer"),
    (["--directions", "1,all"], "several numbers of directions need --cv"),
])
def test_bad_directions_exit_2_with_a_message(tmp_path: Path, capsys, extra: list[str], message: str) -> None:
    argv = ["calibrate", "--targets", str(config_file("targets/paper_targets.yaml")),
            "--free", "fin_link.mass=1e-3:0.2:log", "--free", "fin_link.normal_drag_area=1e-5:0.05:log",
            *extra, "--out", str(tmp_path / "out.yaml")]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out.yaml").exists()


def test_a_subspace_needs_a_valid_rank(world) -> None:  # noqa: F811
    w = world
    with pytest.raises(CalibrationError, match="between 1 and"):
        Subspace.at_start(np.ones((M, N)), w["train"].free, np.full(N, 0.7), w["u0"], 0)
    with pytest.raises(CalibrationError, match="between 1 and"):
        Subspace.at_start(np.ones((M, N)), w["train"].free, np.full(N, 0.7), w["u0"], N + 1)


def test_calibrate_cli_compares_directions_by_cv_and_records_the_choice(tmp_path: Path, capsys) -> None:
    out = tmp_path / "fit.yaml"
    argv = ["calibrate", "--targets", str(config_file("targets/paper_targets.yaml")),
            "--params", str(config_file("start/fish_model_md9.yaml")),
            "--free", "fin_link.normal_drag_area=1e-5:0.05:log",
            "--free", "reactive.trailing_edge_added_mass=1e-3:5:log",
            "--cv", "2", "--directions", "1,all", "--max-evaluations", "3", "--jobs", "1", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "λ=0 K=1" in text and "λ, K directions" in text
    prov = yaml.safe_load(out.read_text())["provenance"]
    cv = json.loads(prov["cross_validation"])
    assert set(cv["cv_error"]) == {"λ=0 K=1", "λ=0"}
    chosen = cv["chosen_directions"]
    best = min(cv["cv_error"], key=lambda k: cv["cv_error"][k])
    assert (chosen == "all") == (best == "λ=0")
    assert set(cv["fold_costs"]) == {"fold 1/2", "fold 2/2"} and "per fold at" in text
    assert sum(c["validation"] for c in cv["fold_costs"].values()) == pytest.approx(
        cv["validation_cost"][best], abs=2e-6)
    assert prov["fitted_directions"].startswith("all" if chosen == "all" else "1 of 2")


def test_cv_in_one_process_reports_each_fold_fit_as_it_ends(world) -> None:  # noqa: F811
    """With --jobs 1 a long CV must not stay silent until every fold is fitted."""
    w = world
    train = w["train"]

    class Counting:
        free = train.free
        calls = 0

        def __call__(self, u: np.ndarray, warm: dict[str, object] | None = None
                     ) -> tuple[np.ndarray, dict[str, object]]:
            Counting.calls += 1
            r, _ = train(u)
            return r, {}

    problem = Counting()
    seen: list[int] = []
    cross_validate(problem, w["u0"], w["units"], make_splits(w["units"], 5, seed=0), M, prior=None,
                   strengths=(0.0,), directions=(STRONG,),
                   progress=lambda msg: seen.append(Counting.calls) if msg.startswith("cv ") else None)
    assert len(seen) == 5
    assert seen == sorted(seen) and seen[0] < seen[1] < seen[-1] <= Counting.calls


@pytest.mark.parametrize(("extra", "message"), [
    ({"direction": [1]}, "unknown key(s) direction"),
    ({"directions": [0]}, "must be 1..2"),
])
def test_bad_free_file_keys_exit_2_with_a_message(tmp_path: Path, capsys, extra: dict[str, object],
                                                   message: str) -> None:
    free_file = tmp_path / "free.yaml"
    free_file.write_text(yaml.safe_dump({"free": ["fin_link.mass=1e-3:0.2:log",
                                                  "fin_link.normal_drag_area=1e-5:0.05:log"], **extra}))
    argv = ["calibrate", "--targets", str(config_file("targets/paper_targets.yaml")), "--free-file", str(free_file),
            "--cv", "groups", "--out", str(tmp_path / "out.yaml")]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out.yaml").exists()
