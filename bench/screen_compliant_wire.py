"""Screen a compliant wire (``bench/compliant_wire.py``) by grid cross-validation (issue 12).

For each wire stiffness K_w [N m/rad] on the grid it evaluates the 25 paper targets with the
compliant tail, the other parameters of ``--params`` as they are, and prints the in-sample RMS of
the unweighted ln(model/paper). K_w = ∞ is the package's own (rigid-wire) evaluation,
``fish_twin.calibration.targets.evaluate``: the start every row is compared with.

κ1 changes the motion here, so each metric is taken at a stated κ1:
- an item's ``kappa1`` where it has one (the 4 Hz, κ2 = 1.31 set: 0.15 N m), else κ1 = 0 (the
  rigid spine; as ``targets.evaluate``, whose mean_P defaults to κ1 = 0 and whose other metrics do
  not depend on κ1);
- κ1*: the κ1 of least var P_m, searched per condition (a log grid on [1e-3, 40] N m, a finer
  grid round the best point, a parabola through the three best: exact when var P_m is quadratic
  in κ1, M13), then clipped to [κ1_min of the κ1 = 0 cycle, the wire's κ1_max];
- var_P_opt and η_r at that κ1*, η_r against the κ1 = 0 cycle's variance (MODEL.md M15).

Then grid CV as ``bench/screen_pes_spring.py`` (each fold picks K_w by its training items' RMS and
is scored on its held-out items at it), leave one family out and 5-fold with seeds 0, 1, 2.

``--hold-stall-limit`` scores κ1_max (M17) at its rigid-wire value, as if the transmission were
refitted to keep it; ``--merge`` joins the ``--json`` reports of runs side by side; ``--tensions``
prints only var P_m (κ1 = 0) and κ1* at 6 and 7.5 Hz, κ2 = 10.51 (MODEL.md §9's two tensions).

Usage: python bench/screen_compliant_wire.py [--grid 300,100,50,30,20] [--params FILE] [--json FILE]
       python bench/screen_compliant_wire.py --merge A.json B.json [--hold-stall-limit]
       python bench/screen_compliant_wire.py --tensions --grid 300,100,30
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from bench_common import ROOT, save_report
from compliant_wire import Batch, CompliantTail, Cycle
from screen_pes_spring import cv_schemes

from fish_twin.calibration import targets as targets_module
from fish_twin.calibration.cv import data_units
from fish_twin.calibration.fit import CalibrationData
from fish_twin.model.analysis import phase_lag
from fish_twin.model.params import FishParams, load_params

STEADY_BY_K1 = {"mean_P", "peak_tauJ1", "kappa1_min", "mean_thrust", "Eaes_max", "phase_lag"}
OPTIMUM = {"kappa1_star", "var_P_opt", "eta_r"}
COARSE_K1 = np.geomspace(1e-3, 40.0, 13)
"""The first κ1 grid of the κ1* search [N m]."""

Key = tuple[float, float, float]
"""(f [Hz], κ2 [N m], κ1 [N m])."""


def solve(tail: CompliantTail, keys: list[Key]) -> dict[Key, Cycle]:
    """The steady cycle at every (f, κ2, κ1), one batch per frequency (its step count).

    Frequencies go up in turn, each condition starting from the one below it at the same
    (κ2, κ1), its rates scaled by the frequency ratio (continuation); the first from rest.
    """
    by_f: dict[float, list[Key]] = defaultdict(list)
    for k in sorted(set(keys)):
        by_f[k[0]].append(k)
    out: dict[Key, Cycle] = {}
    last: dict[tuple[float, float], tuple[float, np.ndarray]] = {}
    for f in sorted(by_f):
        ks = by_f[f]
        arr = np.array(ks)
        b = Batch(arr[:, 0], arr[:, 1], arr[:, 2])
        x0 = tail.rest_state(b)
        for i, k in enumerate(ks):
            if (k[1], k[2]) in last:
                f_old, x = last[(k[1], k[2])]
                x0[:, i] = x * np.array([1.0, f / f_old, 1.0, f / f_old])
        cyc = tail.steady(b, x0)
        for i, k in enumerate(ks):
            out[k] = _take(cyc, i)
            last[(k[1], k[2])] = (f, cyc.start[:, i])
    return out


def _take(c: Cycle, i: int) -> Cycle:
    return Cycle(**{name: (v if name == "phase" else v[:, i:i + 1] if name == "start" else v[i:i + 1])
                    for name, v in vars(c).items()})


def _var(c: Cycle) -> float:
    return float(np.var(c.power))


def optimum(tail: CompliantTail, conds: list[tuple[float, float]], k1_min: dict[tuple[float, float], float]
            ) -> dict[tuple[float, float], tuple[float, float]]:
    """(κ1* [N m], var P_m at it [W²]) per (f, κ2) (the module docstring's search)."""
    coarse = solve(tail, [(f, k2, float(k)) for f, k2 in conds for k in COARSE_K1])
    fine_keys: list[Key] = []
    for f, k2 in conds:
        v = np.array([_var(coarse[(f, k2, float(k))]) for k in COARSE_K1])
        j = int(np.argmin(v))
        lo, hi = COARSE_K1[max(j - 1, 0)], COARSE_K1[min(j + 1, COARSE_K1.size - 1)]
        fine_keys += [(f, k2, float(k)) for k in np.geomspace(lo, hi, 7)]
    fine = solve(tail, fine_keys)
    k1_max = tail.aes_stiffness_max()
    picks: dict[tuple[float, float], float] = {}
    for f, k2 in conds:
        ks = np.array(sorted(k for (ff, kk, k) in fine if ff == f and kk == k2))
        v = np.array([_var(fine[(f, k2, float(k))]) for k in ks])
        j = min(max(int(np.argmin(v)), 1), ks.size - 2)
        c2, c1, _ = np.polyfit(ks[j - 1:j + 2], v[j - 1:j + 2], 2)
        k_star = -c1 / (2.0 * c2) if c2 > 0 else float(ks[int(np.argmin(v))])
        picks[(f, k2)] = float(np.clip(k_star, k1_min[(f, k2)], k1_max))
    final = solve(tail, [(f, k2, k) for (f, k2), k in picks.items()])
    return {c: (k, _var(final[(c[0], c[1], k)])) for c, k in picks.items()}


def evaluate(params: FishParams, targets: targets_module.TargetSet, kw: float) -> np.ndarray:
    """The compliant model's value of every item (order of ``targets.items``)."""
    tail = CompliantTail(params, kw)
    per_item = [targets_module.target_conditions(params, targets, t) for t in targets.items]
    base_keys: list[Key] = []
    opt_conds: set[tuple[float, float]] = set()
    rest_keys: set[Key] = set()
    for t, conds in zip(targets.items, per_item, strict=True):
        k1 = float(t.aes_stiffness or 0.0)
        if t.metric in STEADY_BY_K1:
            base_keys += [(f, k2, k1) for f, k2 in conds]
        elif t.metric in OPTIMUM:
            opt_conds.update(conds)
        elif t.metric.startswith("amp_"):
            rest_keys.update((f, k2, k1) for f, k2 in conds)
    base_keys += [(f, k2, 0.0) for f, k2 in opt_conds]
    base = solve(tail, base_keys)
    k1_min = {(f, k2): float(tail.aes_stiffness_min(base[(f, k2, 0.0)])[0]) for f, k2 in opt_conds}
    best = optimum(tail, sorted(opt_conds), k1_min)
    rk = sorted(rest_keys)
    amps = tail.from_rest(Batch(*(np.array([k[i] for k in rk]) for i in range(3))), targets.from_rest_window_s)
    amp = {k: {name: float(v[i]) for name, v in amps.items()} for i, k in enumerate(rk)}
    model = np.empty(len(targets.items))
    for i, (t, conds) in enumerate(zip(targets.items, per_item, strict=True)):
        k1 = float(t.aes_stiffness or 0.0)
        if t.metric == "kappa1_max":
            model[i] = tail.aes_stiffness_max()
            continue
        vals = [_metric(t.metric, tail, base, best, amp, (f, k2, k1)) for f, k2 in conds]
        model[i] = (min(vals) if t.range.startswith("min") else max(vals)) if t.range else vals[0]
    return model


def _metric(metric: str, tail: CompliantTail, base: dict[Key, Cycle],
            best: dict[tuple[float, float], tuple[float, float]], amp: dict[Key, dict[str, float]], key: Key) -> float:
    f, k2, k1 = key
    if metric.startswith("amp_"):
        return amp[key]["theta_s" if metric == "amp_thetas" else metric[4:]]
    if metric in OPTIMUM:
        k_star, var_star = best[(f, k2)]
        if metric == "kappa1_star":
            return k_star
        return var_star if metric == "var_P_opt" else 1.0 - var_star / _var(base[(f, k2, 0.0)])
    c = base[key]
    if metric == "mean_P":
        return float(np.mean(c.power))
    if metric == "peak_tauJ1":
        return float(np.max(np.abs(c.joint_torque)))
    if metric == "kappa1_min":
        return float(tail.aes_stiffness_min(c)[0])
    if metric == "mean_thrust":
        return float(np.mean(c.thrust))
    if metric == "Eaes_max":
        return float(0.5 * k1 * np.max(c.beta**2))
    if metric == "phase_lag":
        return float(phase_lag(c.theta1, c.theta2, c.phase)[0])
    raise ValueError(f"metric {metric!r} has no compliant-wire evaluation")


def tensions(params: FishParams, kw: float, pes_stiffness: float = 10.51,
             frequencies_hz: tuple[float, float] = (6.0, 7.5)) -> dict[str, list[float]]:
    """MODEL.md §9's two tensions at κ2 [N m]: var P_m at κ1 = 0 [W²] and κ1* [N m] at both frequencies."""
    tail = CompliantTail(params, kw)
    k2 = targets_module.resolve_pes_stiffness(params, pes_stiffness)
    conds = [(f, k2) for f in frequencies_hz]
    base = solve(tail, [(f, k, 0.0) for f, k in conds])
    k1_min = {c: float(tail.aes_stiffness_min(base[(c[0], c[1], 0.0)])[0]) for c in conds}
    best = optimum(tail, conds, k1_min)
    return {"var_rigid_spine": [_var(base[(f, k, 0.0)]) for f, k in conds],
            "kappa1_star": [best[c][0] for c in conds]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", default="300,100,50,30,20", help="wire stiffnesses K_w [N m/rad], a,b,c")
    ap.add_argument("--params", type=Path, default=ROOT / "config" / "fish.yaml")
    ap.add_argument("--targets", type=Path, default=ROOT / "config" / "targets" / "paper_targets.yaml")
    ap.add_argument("--json", default=None)
    ap.add_argument("--merge", nargs="+", type=Path, default=[],
                    help="instead of evaluating, take the items of these --json reports (same params)")
    ap.add_argument("--hold-stall-limit", action="store_true",
                    help="score κ1_max (M17) at its rigid-wire value, as if the transmission were refitted to keep it")
    ap.add_argument("--tensions", action="store_true",
                    help="only print var P_m (κ1 = 0) and κ1* at 6 and 7.5 Hz, κ2 = 10.51, per K_w of --grid")
    args = ap.parse_args()
    params = load_params(args.params)
    if args.tensions:
        for kw in [float(v) for v in args.grid.split(",")]:
            r = tensions(params, kw)
            v, k = r["var_rigid_spine"], r["kappa1_star"]
            print(f"K_w = {kw:g} N m/rad, κ2 = 10.51, 6 → 7.5 Hz: var P_m (κ1 = 0) {v[0]:.0f} → {v[1]:.0f} W² "
                  f"({v[1] / v[0]:.2f}×), κ1* {k[0]:.2f} → {k[1]:.2f} N m", flush=True)
        return 0
    targets = targets_module.load_targets(args.targets)
    units = data_units(CalibrationData(targets=targets))
    grid = [] if args.merge else [float(v) for v in args.grid.split(",")]
    start = np.array([u.error(targets_module.evaluate(params, targets).residual) for u in units])
    errors: dict[float, np.ndarray] = {math.inf: start}
    report: dict[str, Any] = {"params": str(args.params), "start_rms": float(np.sqrt(np.mean(start ** 2))),
                              "in_sample_rms": {}, "items": {"id": [u.label for u in units]}}
    print(f"compliant wire: in-sample RMS over {len(units)} items (rigid wire {report['start_rms']:.4f})")
    for path in args.merge:
        for key, e in json.loads(path.read_text(encoding="utf-8"))["items"].items():
            if key not in ("id", "inf"):
                errors[float(key)] = np.array(e)
    for kw in grid:
        t0 = time.perf_counter()
        model = evaluate(params, targets, kw)
        errors[kw] = np.array([u.error(targets_module.residuals(targets, model)) for u in units])
        print(f"  K_w = {kw:>8g} N m/rad evaluated in {time.perf_counter() - t0:.0f} s", flush=True)
    if args.hold_stall_limit:
        held = [i for i, u in enumerate(units) if targets.items[u.index[0]].metric == "kappa1_max"]
        for kw in errors:
            errors[kw][held] = start[held]
        report["hold_stall_limit"] = True
    for kw in sorted(errors, reverse=True):
        report["items"][f"{kw:g}"] = errors[kw].tolist()
        report["in_sample_rms"][f"{kw:g}"] = rms = float(np.sqrt(np.mean(errors[kw] ** 2)))
        print(f"  K_w = {kw:>8g} N m/rad  {rms:.4f}")
    cv_schemes(errors, start, units, report)
    save_report(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
