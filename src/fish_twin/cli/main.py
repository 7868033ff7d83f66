"""``fish-twin``: offline design work with the same physics the nodes run.

Commands: ``simulate`` (metrics of one condition, optional plot), ``tune`` (optimal AES),
``map`` (f × PES thickness maps, CSV + PNG), ``max-frequency`` (M20), ``analyze`` and ``bag``
(recorded bags), ``compare`` and ``calibrate`` (against published targets and bags). Every command takes
``--params FILE`` and the model options; thicknesses in mm or stiffnesses in N m.
Exit codes: 0 success, 2 bad input (arguments, parameter file, no steady state).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fish_twin.cli.calibrate import add_calibration_commands
from fish_twin.model.analysis import (
    Objective,
    StiffnessMap,
    cycle_metrics,
    from_rest_amplitudes,
    max_safe_frequency,
    stiffness_map,
    tune,
)
from fish_twin.model.errors import FishTwinError
from fish_twin.model.params import (
    ChordLength,
    FishParams,
    Hydrodynamics,
    ModelConvention,
    load_params,
)
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import (
    VarianceQuadratic,
    aes_stiffness,
    aes_thickness,
    pes_stiffness,
    variance_range,
)

__all__ = ["build_parser", "main"]


class CliError(FishTwinError):
    """A command-line request that cannot be carried out (exit code 2)."""


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return value


def value_list(text: str) -> list[float]:
    """``start:stop:step`` (stop included) or a comma list; every value > 0."""
    try:
        if ":" in text:
            start, stop, step = (float(x) for x in text.split(":"))
            if step <= 0 or stop < start:
                raise ValueError
            values = list(np.round(np.arange(start, stop + 0.5 * step, step), 12))
        else:
            values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected start:stop:step (step > 0) or a comma list") from None
    if not values or any(not math.isfinite(v) or v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: values must be finite and > 0")
    return values


def _add_model_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("model")
    g.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file (default: config/fish.yaml)")
    g.add_argument("--convention", choices=[c.value for c in ModelConvention],
                   help="transmission convention (MODEL.md §4); default from the parameter file")
    g.add_argument("--hydrodynamics", choices=[h.value for h in Hydrodynamics],
                   help="fin hydrodynamics (MODEL.md §9); default from the parameter file")
    g.add_argument("--chord-length", choices=[c.value for c in ChordLength],
                   help="AES chord model (M3); default from the parameter file")


def _add_pes(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--pes-thickness-mm", type=positive_float, metavar="MM",
                   help="PES thickness d_T2 [mm] (default: the parameter file's)")
    g.add_argument("--pes-stiffness", type=positive_float, metavar="N_M", help="PES stiffness κ2 [N m]")


def _add_aes(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--aes-thickness-mm", type=positive_float, metavar="MM",
                   help="installed AES thickness d_T1 [mm] (default: the parameter file's)")
    g.add_argument("--aes-stiffness", type=nonnegative_float, metavar="N_M",
                   help="installed AES stiffness κ1 [N m] (0 = rigid spine)")


def _params(args: argparse.Namespace) -> FishParams:
    params = load_params(args.params)
    changes = {f"model.{key}": getattr(args, attr) for key, attr in
               (("model_convention", "convention"), ("hydrodynamics", "hydrodynamics"),
                ("chord_length", "chord_length")) if getattr(args, attr, None)}
    return params.replace(**changes) if changes else params


def _pes(args: argparse.Namespace, params: FishParams) -> float:
    if args.pes_stiffness is not None:
        return float(args.pes_stiffness)
    if args.pes_thickness_mm is not None:
        return float(pes_stiffness(params, args.pes_thickness_mm * 1e-3))
    return params.pes_stiffness


def _aes(args: argparse.Namespace, params: FishParams) -> float:
    if args.aes_stiffness is not None:
        return float(args.aes_stiffness)
    if args.aes_thickness_mm is not None:
        return float(aes_stiffness(params, args.aes_thickness_mm * 1e-3))
    return params.aes_stiffness


def _options(params: FishParams) -> dict[str, str]:
    m = params.model
    return {"params_file": params.source, "model_convention": m.model_convention.value,
            "hydrodynamics": m.hydrodynamics.value, "chord_length": m.chord_length.value}


def _emit(data: dict[str, Any]) -> None:
    clean = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in data.items()}
    sys.stdout.write(yaml.safe_dump(clean, sort_keys=False, allow_unicode=True))


def _refuse_existing(path: Path, force: bool) -> None:
    if path.exists() and not force:
        raise CliError(f"{path} already exists (use --force to overwrite)")


def cmd_simulate(args: argparse.Namespace) -> int:
    params = _params(args)
    k2, k1 = _pes(args, params), _aes(args, params)
    if args.bag is not None:
        return _simulate_bag(args, params, k1, k2)
    if args.plot is not None:
        _refuse_existing(args.plot, args.force)
    traj = periodic_steady_state(params, args.frequency, k2)
    metrics = cycle_metrics(traj, k1).row()
    out: dict[str, Any] = {**_options(params), **metrics,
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
    _emit(out)
    return 0


def _simulate_bag(args: argparse.Namespace, params: FishParams, k1: float, k2: float) -> int:
    from fish_twin.bag.simulate import write_simulated_bag

    if args.bag.exists():
        raise CliError(f"{args.bag} already exists (a bag is never overwritten)")
    result = write_simulated_bag(params, args.bag, frequency_hz=args.frequency, duration_s=args.duration,
                                 aes_stiffness=k1, pes_stiffness=k2, rate_hz=args.rate_hz,
                                 window_cycles=args.window_cycles, namespace=args.namespace, storage=args.storage)
    _emit({**_options(params), "bag": str(result.path), "messages": result.messages, "commands": result.commands,
           "windows": result.windows, "seconds_simulated": result.seconds_simulated,
           "seconds_wall": result.seconds_wall, "real_time_factor": result.seconds_simulated / result.seconds_wall,
           "aes_stiffness": k1, "pes_stiffness": k2, "frequency_hz": args.frequency,
           "interrupted": result.interrupted})
    if result.interrupted:
        print(f"interrupted: {args.bag} closed intact with the first {result.seconds_simulated:g} s "
              f"({result.messages} messages)", file=sys.stderr)
        return 130
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    from fish_twin.bag.analyze import analyze_bag, write_outputs

    if args.out is not None and args.out.exists():
        raise CliError(f"{args.out} already exists (nothing is overwritten)")
    params = load_params(args.params) if args.params is not None else None
    if args.hydrodynamics is not None:
        params = (params or _bag_params(args.bag)).replace(**{"model.hydrodynamics": args.hydrodynamics})
    analysis = analyze_bag(args.bag, params=params, aes_stiffness=args.aes_stiffness, skip_s=args.skip_s)
    rows = analysis.windows
    print(f"{'start [s]':>10} {'f [Hz]':>8} {'mean P [W]':>11} {'var P [W²]':>11} {'κ1 inst':>9} {'κ1*':>9}",
          file=sys.stderr)
    for w in rows:
        print(f"{w.window_start_s:>10.3f} {w.frequency_hz:>8.4f} {w.power_mean:>11.4f} {w.power_var:>11.3f} "
              f"{w.aes_stiffness:>9.4f} {-w.ab_cov / w.b_var:>9.4f}", file=sys.stderr)
    summary = dict(analysis.summary)
    if args.out is not None:
        from fish_twin.cli.plots import plot_bag

        summary["files"] = [*write_outputs(analysis, args.out), *plot_bag(analysis, args.out, params or load_params())]
        summary["out"] = str(args.out)
    _emit(summary)
    return 0


def _bag_params(bag: Path) -> FishParams:
    """The parameter set stored in a bag's metadata (else config/fish.yaml)."""
    from fish_twin.bag.analyze import bag_params, bag_paths, custom_data

    return bag_params(custom_data(bag_paths(bag)), bag)


def cmd_bag_recover(args: argparse.Namespace) -> int:
    from fish_twin.bag.recover import recover_bag

    _emit(recover_bag(args.dir, args.out))
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    params = _params(args)
    k2 = _pes(args, params)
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
    _emit({**_options(params), **result})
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
    params = _params(args)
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
    _emit({**_options(params), "out": str(out), "files": files,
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
    params = _params(args)
    if not args.f_low < args.f_high:
        raise CliError(f"--f-low {args.f_low} must be below --f-high {args.f_high}")
    result = max_safe_frequency(params, _pes(args, params), f_low=args.f_low, f_high=args.f_high)
    _emit({**_options(params), **result.__dict__})
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fish-twin", description="Offline physics of the wire-driven elastic robotic fish (SI units).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("simulate", help="steady-state metrics at one (f, κ1, κ2), as YAML",
                       description="Periodic steady state at one condition: power, torque, angles, "
                                   "thrust, bounds; optional from-rest amplitudes and a PNG plot.")
    p.add_argument("--frequency", type=positive_float, required=True, metavar="HZ",
                   help="tail-beat frequency f [Hz]")
    _add_aes(p)
    _add_pes(p)
    p.add_argument("--from-rest", type=positive_float, metavar="S",
                   help="also report amplitudes over the first S seconds from rest")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="draw T_m, P_m, angles, thrust, E_aes")
    p.add_argument("--cycles", type=int, default=2, help="cycles drawn by --plot (default 2)")
    p.add_argument("--force", action="store_true", help="overwrite an existing plot file")
    g = p.add_argument_group("bag (--bag): the live graph's topics from the model")
    g.add_argument("--bag", type=Path, metavar="DIR", help="write a rosbag2 bag (must not exist)")
    g.add_argument("--duration", type=positive_float, default=60.0, metavar="S", help="simulated seconds")
    g.add_argument("--rate-hz", type=positive_float, default=1000.0, help="command rate")
    g.add_argument("--window-cycles", type=int, default=6, help="cycles per motor/power_stats window")
    g.add_argument("--namespace", default="/fish")
    g.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    _add_model_options(p)
    p.set_defaults(handler=cmd_simulate)

    p = sub.add_parser("analyze", help="power statistics and κ1* recomputed from a bag",
                       description="Per-window power statistics, κ1* from A = P − κ1,inst·B, η_r, thrust, "
                                   "amplitudes; plots and tables with --out.")
    p.add_argument("bag", type=Path, metavar="BAG", help="bag directory (or a directory of split parts)")
    p.add_argument("--out", type=Path, metavar="DIR", help="write summary.yaml, windows.csv, PNGs (new dir)")
    p.add_argument("--aes-stiffness", type=nonnegative_float, metavar="N_M",
                   help="installed κ1 (default: from the bag's motor/power_stats or metadata)")
    p.add_argument("--skip-s", type=nonnegative_float, default=1.0, metavar="S",
                   help="ignore windows starting in the first S seconds (start-up transient)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file (default: the one stored in the bag, else config/fish.yaml)")
    p.add_argument("--hydrodynamics", choices=[h.value for h in Hydrodynamics],
                   help="fin hydrodynamics for the model's bounds (MODEL.md §9); default from the parameters")
    p.set_defaults(handler=cmd_analyze)

    p = sub.add_parser("bag", help="bag tools: recover", description="Bag tools.")
    bag_sub = p.add_subparsers(dest="bag_command", required=True, metavar="BAGCOMMAND")
    q = bag_sub.add_parser("recover", help="rebuild a readable bag from a crashed recording",
                           description="Reads the MCAP chunks a killed recorder left and writes a complete bag.")
    q.add_argument("dir", type=Path, metavar="DIR")
    q.add_argument("--out", type=Path, default=None, metavar="OUT", help="new bag (default DIR_recovered)")
    q.set_defaults(handler=cmd_bag_recover)

    p = sub.add_parser("tune", help="optimal AES stiffness κ1* with bounds and stock thickness",
                       description="κ1* (M14 closed form or M15 exact LP), bounds (M17, M18), best stock "
                                   "thickness (M19), variances and their decline against the rigid spine.")
    p.add_argument("--frequency", type=positive_float, required=True, metavar="HZ")
    _add_pes(p)
    p.add_argument("--objective", choices=[o.value for o in Objective], default="variance")
    p.add_argument("--variance-max", type=positive_float, metavar="W2",
                   help="also report the κ1 range with var(P_m) <= W2 [W²] within the bounds (M16)")
    _add_model_options(p)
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
    _add_model_options(p)
    p.set_defaults(handler=cmd_map)

    p = sub.add_parser("max-frequency", help="highest frequency within the motor's power (M20)",
                       description="Highest f with max_cycle P_m <= P_allow for the AES at κ1*(f) and "
                                   "for the rigid spine, with the thrust at each and the power saved.")
    _add_pes(p)
    p.add_argument("--f-low", type=positive_float, default=0.5, metavar="HZ")
    p.add_argument("--f-high", type=positive_float, default=20.0, metavar="HZ")
    _add_model_options(p)
    p.set_defaults(handler=cmd_max_frequency)

    add_calibration_commands(sub, _add_model_options, _params)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except (FishTwinError, ValueError, OSError) as exc:
        print(f"fish-twin {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
