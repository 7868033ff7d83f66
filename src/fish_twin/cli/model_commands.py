"""``simulate``, ``tune``, ``map`` and ``max-frequency``: design questions answered by the model."""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Any

import numpy as np

from fish_twin.cli.options import (
    CliError,
    add_aes,
    add_model_options,
    add_pes,
    aes_from_args,
    emit,
    model_options,
    model_params,
    pes_from_args,
    positive_float,
    positive_int,
    refuse_existing,
    value_list,
)
from fish_twin.model.analysis import (
    Objective,
    StiffnessMap,
    cycle_metrics,
    from_rest_amplitudes,
    max_safe_frequency,
    stiffness_map,
    tune,
)
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import VarianceQuadratic, aes_thickness, variance_range

__all__ = ["add_model_commands"]


def cmd_simulate(args: argparse.Namespace) -> int:
    params = model_params(args)
    k2, k1 = pes_from_args(args, params), aes_from_args(args, params)
    if args.bag is not None:
        from fish_twin.cli.bag_commands import simulate_bag

        return simulate_bag(args, params, k1, k2)
    if args.plot is not None:
        refuse_existing(args.plot, args.force)
    traj = periodic_steady_state(params, args.frequency, k2)
    metrics = cycle_metrics(traj, k1).row()
    out: dict[str, Any] = {**model_options(params), **metrics,
                           "steady_residual": float(traj.residual[0]),
                           "steps_per_cycle": traj.steps_per_cycle}
    if args.from_rest is not None:
        amps = from_rest_amplitudes(params, args.frequency, k2, args.from_rest)
        out.update({f"from_rest_{k}": float(v[0]) for k, v in amps.items()})
        out["from_rest_window_s"] = args.from_rest
    if args.plot is not None:
        from fish_twin.cli.plots import plot_cycle
        plot_cycle(traj, k1, args.plot, cycles=args.cycles)
        out["plot"] = str(args.plot)
    emit(out)
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    params = model_params(args)
    k2 = pes_from_args(args, params)
    traj = periodic_steady_state(params, args.frequency, k2)
    result = tune(params, args.frequency, k2, objective=Objective(args.objective), traj=traj).as_dict()
    result["aes_thickness_optimal_mm"] = result["aes_thickness_optimal"] * 1e3
    result["stock_thickness_mm"] = result["stock_thickness"] * 1e3
    if args.variance_max is not None:
        a, b = traj.power_split()
        interval = variance_range(VarianceQuadratic.from_samples(a[0], b[0]), args.variance_max,
                                  result["aes_stiffness_min"], result["aes_stiffness_max"])
        result["variance_max"] = args.variance_max
        result["aes_stiffness_range"] = list(interval) if interval is not None else None
        result["aes_thickness_range_mm"] = ([float(aes_thickness(params, k)) * 1e3 for k in interval]
                                            if interval is not None else None)
    if args.interval:
        from fish_twin.model.tune_interval import tune_intervals

        if params.uncertainty is None:
            raise CliError(f"--interval: {params.source} has no uncertainty section "
                           "(a file written by fish-twin calibrate has one)")
        result["interval_95"] = tune_intervals(params, args.frequency, k2, objective=Objective(args.objective),
                                               max_frequency=not args.no_max_frequency)
        if "warning" in result["interval_95"]:
            print(f"fish-twin tune: WARNING: interval {result['interval_95']['warning']}", file=sys.stderr)
    emit({**model_options(params), **result})
    return 0


def _write_map_csv(result: StiffnessMap, path: Path) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["frequency_hz", "pes_thickness_m", "pes_stiffness", *StiffnessMap.FIELDS])
        for i, f in enumerate(result.frequency_hz):
            for j, d in enumerate(result.pes_thickness):
                w.writerow([f"{f:.6g}", f"{d:.6g}", f"{result.pes_stiffness[j]:.10g}",
                            *(f"{getattr(result, name)[i, j]:.10g}" for name in StiffnessMap.FIELDS)])


def _progress(done: int, total: int) -> None:
    width = 30
    filled = int(width * done / total)
    sys.stderr.write(f"\rmap [{'#' * filled}{'.' * (width - filled)}] {done}/{total} frequencies")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def cmd_map(args: argparse.Namespace) -> int:
    params = model_params(args)
    out: Path = args.out
    if out.exists() and any(out.iterdir()) and not args.force:
        raise CliError(f"{out} already exists and is not empty (use --force to overwrite)")
    result = stiffness_map(params, args.frequencies, [d * 1e-3 for d in args.pes_thicknesses_mm],
                           rows_per_batch=5, progress=None if args.quiet else _progress)
    out.mkdir(parents=True, exist_ok=True)
    _write_map_csv(result, out / "map.csv")
    files = ["map.csv"]
    if not args.no_plots:
        from fish_twin.cli.plots import plot_map
        for name in StiffnessMap.FIELDS:
            plot_map(result, name, out / f"{name}.png")
            files.append(f"{name}.png")
    best = np.unravel_index(np.argmax(result.eta_r), result.eta_r.shape)
    emit({**model_options(params), "out": str(out), "files": files,
           "aes_stiffness_optimal_range": [float(result.aes_stiffness_optimal.min()),
                                           float(result.aes_stiffness_optimal.max())],
           "aes_stiffness_min_range": [float(result.aes_stiffness_min.min()),
                                       float(result.aes_stiffness_min.max())],
           "aes_stiffness_max": result.aes_stiffness_max,
           "eta_r_max": float(result.eta_r[best]),
           "eta_r_max_at": {"frequency_hz": float(result.frequency_hz[best[0]]),
                            "pes_thickness_mm": float(result.pes_thickness[best[1]] * 1e3)}})
    return 0


def cmd_max_frequency(args: argparse.Namespace) -> int:
    params = model_params(args)
    if not args.f_low < args.f_high:
        raise CliError(f"--f-low {args.f_low} must be below --f-high {args.f_high}")
    result = max_safe_frequency(params, pes_from_args(args, params), f_low=args.f_low, f_high=args.f_high)
    emit({**model_options(params), **result.__dict__})
    return 0


def add_model_commands(sub: Any) -> None:
    """Register ``simulate``, ``tune``, ``map`` and ``max-frequency`` on the ``fish-twin`` subparsers."""
    p = sub.add_parser("simulate", help="steady-state metrics at one (f, κ1, κ2), as YAML",
                       description="Periodic steady state at one condition: power, torque, angles, "
                                   "thrust, bounds; optional from-rest amplitudes and a PNG plot.")
    p.add_argument("--frequency", type=positive_float, required=True, metavar="HZ",
                   help="tail-beat frequency f [Hz]")
    add_aes(p)
    add_pes(p)
    p.add_argument("--from-rest", type=positive_float, metavar="S",
                   help="also report amplitudes over the first S seconds from rest")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="draw T_m, P_m, angles, thrust, E_aes")
    p.add_argument("--cycles", type=int, default=2, help="cycles drawn by --plot (default 2)")
    p.add_argument("--force", action="store_true", help="overwrite an existing plot file")
    g = p.add_argument_group("bag (--bag): the live graph's topics from the model")
    g.add_argument("--bag", type=Path, metavar="DIR", help="write a rosbag2 bag (must not exist)")
    g.add_argument("--duration", type=positive_float, default=60.0, metavar="S", help="simulated seconds")
    g.add_argument("--rate-hz", type=positive_float, default=1000.0, help="command rate")
    g.add_argument("--window-cycles", type=positive_int, default=6, help="cycles per motor/power_stats window")
    g.add_argument("--namespace", default="/fish")
    g.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    add_model_options(p)
    p.set_defaults(handler=cmd_simulate)

    p = sub.add_parser("tune", help="optimal AES stiffness κ1* with bounds and stock thickness",
                       description="κ1* (M14 closed form or M15 exact LP), bounds (M17, M18), best stock "
                                   "thickness (M19), variances and their decline against the rigid spine.")
    p.add_argument("--frequency", type=positive_float, required=True, metavar="HZ")
    add_pes(p)
    p.add_argument("--objective", choices=[o.value for o in Objective], default="variance")
    p.add_argument("--variance-max", type=positive_float, metavar="W2",
                   help="also report the κ1 range with var(P_m) <= W2 [W²] within the bounds (M16)")
    p.add_argument("--interval", action="store_true",
                   help="95 %% intervals of κ1*, its stock thickness and f_max from the parameter file's "
                        "posterior covariance (its uncertainty section)")
    p.add_argument("--no-max-frequency", action="store_true", help="with --interval: skip f_max (faster)")
    add_model_options(p)
    p.set_defaults(handler=cmd_tune)

    p = sub.add_parser("map", help="maps over frequency × PES thickness (CSV + heatmap PNGs)",
                       description="κ1*, variances, η_r, η_a, mean power, peak τJ1, θs and φs over a grid.")
    p.add_argument("--frequencies", type=value_list, default=value_list("0.5:7.5:0.5"), metavar="LIST",
                   help="frequencies [Hz]: start:stop:step or a comma list (default 0.5:7.5:0.5)")
    p.add_argument("--pes-thicknesses-mm", type=value_list, default=value_list("0.2:0.8:0.1"),
                   metavar="LIST", help="PES thicknesses [mm] (default 0.2:0.8:0.1)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-plots", action="store_true", help="write the CSV only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--force", action="store_true", help="write into a non-empty directory")
    add_model_options(p)
    p.set_defaults(handler=cmd_map)

    p = sub.add_parser("max-frequency", help="highest frequency within the motor's power (M20)",
                       description="Highest f with max_cycle P_m <= P_allow for the AES at κ1*(f) and "
                                   "for the rigid spine, with the thrust at each and the power saved.")
    add_pes(p)
    p.add_argument("--f-low", type=positive_float, default=0.5, metavar="HZ")
    p.add_argument("--f-high", type=positive_float, default=20.0, metavar="HZ")
    add_model_options(p)
    p.set_defaults(handler=cmd_max_frequency)
