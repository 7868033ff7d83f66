"""``simulate --bag``, ``analyze`` and ``bag recover``: bags written from the model, and read back."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from fish_twin.cli.options import (
    CliError,
    emit,
    finite_float,
    joint_pair,
    model_options,
    nonnegative_float,
    positive_int,
)
from fish_twin.model.params import FishParams, Hydrodynamics, load_params

__all__ = ["add_bag_commands", "simulate_bag"]


def simulate_bag(args: argparse.Namespace, params: FishParams, k1: float, k2: float) -> int:
    """``simulate --bag``: the live graph's topics from the model into a new bag.

    The exit code is 0, or 130 if interrupted (the bag is then closed intact).
    """
    from fish_twin.bag.simulate import write_simulated_bag

    if args.bag.exists():
        raise CliError(f"{args.bag} already exists (a bag is never overwritten)")
    result = write_simulated_bag(params, args.bag, frequency_hz=args.frequency, duration_s=args.duration,
                                 aes_stiffness=k1, pes_stiffness=k2, rate_hz=args.rate_hz,
                                 window_cycles=args.window_cycles, namespace=args.namespace, storage=args.storage)
    emit({**model_options(params), "bag": str(result.path), "messages": result.messages, "commands": result.commands,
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
    power = args.power
    if power == "auto":
        from fish_twin.bag.measured import has_measured_power

        named = args.command_topic is not None or args.measured_topic is not None
        power = "measured" if named or has_measured_power(args.bag) else "twin"
    if power == "measured":
        from fish_twin.bag.measured import analyze_measured_bag

        analysis = analyze_measured_bag(args.bag, params=params, aes_stiffness=args.aes_stiffness, skip_s=args.skip_s,
                                        stamps=args.stamps, measured_joint=args.measured_joint,
                                        command_joints=args.command_joints,
                                        cycles=args.window_cycles, measured_delay_s=args.measured_delay_s,
                                        command_topic=args.command_topic, measured_topic=args.measured_topic)
    else:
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
    emit(summary)
    return 0


def _bag_params(bag: Path) -> FishParams:
    """The parameter set stored in a bag's metadata (else config/fish.yaml)."""
    from fish_twin.bag.analyze import bag_params, bag_paths, custom_data

    return bag_params(custom_data(bag_paths(bag)), bag)


def cmd_bag_recover(args: argparse.Namespace) -> int:
    from fish_twin.bag.recover import recover_bag

    emit(recover_bag(args.dir, args.out))
    return 0


def cmd_bag_info(args: argparse.Namespace) -> int:
    from fish_twin.bag.info import bag_info

    emit(bag_info(args.dir))
    return 0


def add_bag_commands(sub: Any) -> None:
    """Register ``analyze``, ``bag info`` and ``bag recover`` on the ``fish-twin`` subparsers."""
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
    p.add_argument("--power", choices=["auto", "twin", "measured"], default="auto",
                   help="whose motor power: the twin's (tail/joint_states + motor/state) or the fish's measured one "
                        "(motor/state_measured or motor/power_measured, paired with reel/command; MODEL.md §5); "
                        "auto: measured if the bag records it")
    p.add_argument("--stamps", choices=["header", "receive"], default="header",
                   help="measured: time commands and measurements by their header stamps, or by the bag's receive "
                        "time (clocks not synchronised, unstamped commands); a Float64 power is always by receive time")
    p.add_argument("--measured-joint", default="motor", metavar="NAME",
                   help="measured: the motor's joint in motor/state_measured (other joints are left out)")
    p.add_argument("--command-joints", type=joint_pair, default=("motor", "reel"), metavar="MOTOR,REEL",
                   help="measured: the names of the motor and reel joints in reel/command")
    p.add_argument("--measured-delay-s", type=finite_float, default=0.0, metavar="S",
                   help="measured: how much later than the motor's instant a measurement is timed (transport, a "
                        "driver's filter), taken off its time; 1 ms uncorrected moves κ1* by ~5 %% at 6 Hz")
    p.add_argument("--command-topic", metavar="TOPIC",
                   help="measured: the controller's command topic (default */reel/command)")
    p.add_argument("--measured-topic", metavar="TOPIC",
                   help="measured: the measured power's topic, a JointState or a Float64 "
                        "(default */motor/state_measured or */motor/power_measured)")
    p.add_argument("--window-cycles", type=positive_int, default=None, metavar="N",
                   help="measured: motor cycles per window (default: the recorded motor/power_stats', else 6)")
    p.set_defaults(handler=cmd_analyze)

    p = sub.add_parser("bag", help="bag tools: info, recover", description="Bag tools.")
    bag_sub = p.add_subparsers(dest="bag_command", required=True, metavar="BAGCOMMAND")
    q = bag_sub.add_parser("info", help="what a bag holds (topics, types, counts, rates, QoS, our metadata)",
                           description="Storage, parts, span, and per topic its type, count, mean rate and offered "
                                       "QoS, as YAML (what `ros2 bag info` tells, without rosbag2).")
    q.add_argument("dir", type=Path, metavar="BAG", help="bag directory (or a directory of split parts)")
    q.set_defaults(handler=cmd_bag_info)
    q = bag_sub.add_parser("recover", help="rebuild a readable bag from a crashed recording",
                           description="Reads the MCAP chunks a killed recorder left and writes a complete bag.")
    q.add_argument("dir", type=Path, metavar="DIR")
    q.add_argument("--out", type=Path, default=None, metavar="OUT", help="new bag (default DIR_recovered)")
    q.set_defaults(handler=cmd_bag_recover)
