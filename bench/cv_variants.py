"""The model form chosen by cross-validation: every variant, both CV schemes, one table (issue 12).

For each variant (hydrodynamics and free parameter set, from its start file in config/start/),
runs ``fish-twin calibrate --cv groups`` (leave one target family out) and ``--cv 5`` against
config/targets/paper_targets.yaml with the variant's prior strengths (including ``inf``: keep
the start), writes each calibrated file under ``--out`` and prints the Markdown table the README
carries: per variant the in-sample error of the final fit, the CV errors, the start's own error
and the worst family. The variant with the lowest leave-one-group-out error is the one to ship as
config/fish.yaml.

Errors are RMS over the 25 weighted items of the unweighted ln(model/paper) (η_r through 1 − η_r).

Usage: python bench/cv_variants.py --out DIR [--variants morison,reactive,reactive_damped,...] [--json FILE]
       [--directions 1,2,3,5,all] [--prior-strength 0,3,inf]
Takes 30–90 s per variant and scheme on 2 cores (2026-12-21; 743 s for the default three, both
schemes); ``--directions`` (compare fitting only K directions, passed to ``calibrate``) multiplies
that by the number of K.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from bench_common import save_report

from fish_twin.calibration.cv import data_units
from fish_twin.calibration.fit import CalibrationData
from fish_twin.calibration.targets import evaluate, load_targets
from fish_twin.model.params import load_params

ROOT = Path(__file__).resolve().parents[1]
# variant: (start file, free file, model options passed to calibrate). The MODEL.md options not in a
# start file (the energy-consistent transmission convention of §4, the arc chord of M3) are variants
# of their own: the same start and free parameters, the model form changed.
VARIANTS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "morison": ("config/start/fish_model_md8.yaml", "config/calibrate_morison.yaml", ()),
    "reactive": ("config/start/fish_model_md9.yaml", "config/calibrate_reactive.yaml", ()),
    "reactive_damped": ("config/start/fish_model_md9.yaml", "config/calibrate_reactive_damped.yaml", ()),
    "reactive_energy_consistent": ("config/start/fish_model_md9.yaml", "config/calibrate_reactive.yaml",
                                   ("--convention", "energy_consistent")),
    "reactive_arc": ("config/start/fish_model_md9.yaml", "config/calibrate_reactive.yaml",
                     ("--chord-length", "arc")),
    "morison_energy_consistent": ("config/start/fish_model_md8.yaml", "config/calibrate_morison.yaml",
                                  ("--convention", "energy_consistent")),
    "morison_arc": ("config/start/fish_model_md8.yaml", "config/calibrate_morison.yaml",
                    ("--chord-length", "arc")),
}
DEFAULT_VARIANTS = "morison,reactive,reactive_damped"


def in_sample_error(path: Path) -> float:
    """RMS unweighted error of a parameter file over the weighted targets."""
    targets = load_targets(ROOT / "config" / "targets" / "paper_targets.yaml")
    units = data_units(CalibrationData(targets=targets))
    r = evaluate(load_params(path), targets).residual
    return float(np.sqrt(np.mean([u.error(r) ** 2 for u in units])))


def run(variant: str, scheme: str, out: Path, extra: list[str]) -> dict[str, Any]:
    start, free, model = VARIANTS[variant]
    target = out / f"{variant}_cv_{scheme}.yaml"
    cmd = [sys.executable, "-c", "import sys; from fish_twin.cli.main import main; sys.exit(main(sys.argv[1:]))",
           "calibrate", "--targets",
           str(ROOT / "config/targets/paper_targets.yaml"), "--params", str(ROOT / start), "--free-file",
           str(ROOT / free), "--cv", scheme, *model, *extra, "--out", str(target), "--force"]
    t0 = time.perf_counter()
    with (out / f"{variant}_cv_{scheme}.log").open("w") as log:
        subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    cv = json.loads(load_params(target).provenance["cross_validation"])
    return {"file": str(target), "wall_s": time.perf_counter() - t0, **cv,
            "fit_error": in_sample_error(target)}


def chosen_key(cv: dict[str, Any]) -> str:
    """The chosen candidate's key in the summary's ``cv_error``: ``3``, or ``λ=3 K=1`` with directions."""
    strength = cv.get("chosen_strength", 0)
    if "chosen_directions" not in cv:
        return f"{strength:g}"
    k = cv["chosen_directions"]
    return f"λ={strength:g}" + ("" if k == "all" or strength == float("inf") else f" K={k}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--variants", default=DEFAULT_VARIANTS, help=f"any of {','.join(VARIANTS)}")
    ap.add_argument("--schemes", default="groups,5")
    ap.add_argument("--json", default=None)
    ap.add_argument("--directions", default=None, help="passed to calibrate: K directions to compare")
    ap.add_argument("--prior-strength", default=None, help="passed to calibrate: strengths to compare")
    args = ap.parse_args()
    extra = [a for opt, v in (("--directions", args.directions), ("--prior-strength", args.prior_strength))
             if v is not None for a in (opt, v)]
    args.out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {}
    for variant in args.variants.split(","):
        report[variant] = {s: run(variant, s, args.out, extra) for s in args.schemes.split(",")}
        print(f"{variant}: " + json.dumps({s: {k: v for k, v in r.items() if k != "held_out_errors"}
                                           for s, r in report[variant].items()}), flush=True)
    print("\n| variant | start error | fit error (in sample) | CV error, leave one family out (λ) "
          "| CV error, 5-fold (λ) | worst family (CV) |")
    print("|---|---|---|---|---|---|")
    for variant, r in report.items():
        g, k = r.get("groups", {}), r.get("5", {})
        best_g = g.get("cv_error", {}).get(chosen_key(g), float("nan")) if g else float("nan")
        best_k = k.get("cv_error", {}).get(chosen_key(k), float("nan")) if k else float("nan")
        print(f"| {variant} | {g.get('start_error', float('nan')):.3f} | {g.get('fit_error', float('nan')):.3f} "
              f"| {best_g:.3f} ({chosen_key(g)}) | {best_k:.3f} ({chosen_key(k)}) "
              f"| {g.get('worst_group', '')} |")
    save_report(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
