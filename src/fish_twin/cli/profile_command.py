"""``profile``: a mission profile with a variable-stiffness AES against the best fixed one.

Offline, the profile runs through the live layer (:func:`fish_twin.live.profile_run.run_profile`);
with ``--bag`` the recording of the live graph (``run_twin.py --schedule --profile ... --record``)
is measured the same way and compared: with the offline run on the same cycles, and, where the
bag holds ``aes/stiffness``, with it replayed at the live setpoints' times (the power chain
alone, what ``agrees_within_2_percent`` judges; ``setpoint_lateness_max_s`` says how late the
scheduler's setpoints acted).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from fish_twin.cli.options import (
    CliError,
    add_model_options,
    add_pes,
    emit,
    model_options,
    model_params,
    nonnegative_float,
    pes_from_args,
    positive_float,
    value_list,
)
from fish_twin.live.profile_run import (
    ProfileMetrics,
    best_fixed_stiffness,
    fresh_window_starts,
    profile_metrics,
    run_profile,
)
from fish_twin.live.stiffness_schedule import ScheduleSettings, StiffnessScheduler, model_table
from fish_twin.model.mission_profile import FrequencyProfile

__all__ = ["add_profile_command"]


def _metrics(m: ProfileMetrics) -> dict[str, Any]:
    return {"energy_j": m.energy_j, "mean_power_w": m.mean_power_w, "peak_power_w": m.peak_power_w,
            "power_var_w2": m.power_var_w2, "windows": m.windows}


def cmd_profile(args: argparse.Namespace) -> int:
    """``fish-twin profile``: energy, peak power and variance, scheduled vs best fixed AES."""
    params = model_params(args)
    profile = FrequencyProfile.parse(args.profile)
    k2 = pes_from_args(args, params)
    grid = [float(x) for x in args.schedule_frequencies]
    table, minimum = model_table(params, k2, grid)
    lower, upper = (args.aes_range or (0.0, 0.0))
    settings = ScheduleSettings(time_constant_s=args.time_constant, hysteresis=args.hysteresis,
                                publish_period_s=args.publish_period, lower=lower, upper=upper)
    scheduler = StiffnessScheduler(table, settings, minimum=minimum)
    duration = args.duration or profile.duration_s
    if not duration > args.skip:
        raise CliError(f"the profile ({duration:g} s) must last longer than --skip {args.skip:g} s")
    run = run_profile(params, profile, pes_stiffness=k2, scheduler=scheduler, rate_hz=args.rate,
                      window_cycles=args.window_cycles, duration_s=duration)
    start, end = args.skip, duration
    f_used = [profile.frequency_at(t) for t in np.linspace(0.0, duration, 400)]
    fixed_lower = max(m for f, m in zip(table.frequencies_hz, minimum, strict=True)
                      if min(f_used) - 0.25 <= f <= max(f_used) + 0.25)
    inside = [w for w in run.windows if w.window_start_s >= start]
    fixed = best_fixed_stiffness(inside, fixed_lower)
    scheduled = run.scheduled_metrics(start_s=start, end_s=end)
    best = run.fixed_metrics(fixed, start_s=start, end_s=end)
    rigid = run.fixed_metrics(0.0, start_s=start, end_s=end)
    out: dict[str, Any] = {
        **model_options(params), "profile": args.profile, "pes_stiffness": k2, "span_s": [start, end],
        "actuator": {"aes_stiffness_min": scheduler.follower.lower, "aes_stiffness_max": scheduler.follower.upper,
                     "time_constant_s": args.time_constant, "max_rate": scheduler.follower.max_rate,
                     "hysteresis": args.hysteresis},
        "offline": {"scheduled": _metrics(scheduled), "setpoints": len(run.setpoints),
                    "best_fixed": {"aes_stiffness": fixed, **_metrics(best)}, "rigid": _metrics(rigid)},
        "scheduled_vs_best_fixed": {
            "energy": scheduled.energy_j / best.energy_j - 1.0,
            "peak_power": scheduled.peak_power_w / best.peak_power_w - 1.0,
            "power_var": scheduled.power_var_w2 / best.power_var_w2 - 1.0}}
    if args.bag is not None:
        from fish_twin.bag.profile import read_profile_run
        live = read_profile_run(args.bag)
        got = profile_metrics(live.t, live.power, live.windows, start_s=start, end_s=end)
        # The same cycles: the offline windows begin where the recording's do (profile_run.py).
        starts = fresh_window_starts(live.windows)
        def offline(replay: list[tuple[float, float]] | None) -> ProfileMetrics:
            return run_profile(params, profile, pes_stiffness=k2, scheduler=StiffnessScheduler(
                table, settings, minimum=minimum), rate_hz=args.rate, window_cycles=args.window_cycles,
                duration_s=duration, align_to=starts, replay=replay).scheduled_metrics(start_s=start, end_s=end)
        aligned = offline(None)
        difference = got.relative_difference(aligned)
        out["live"] = {"scheduled": _metrics(got), "setpoints": len(live.setpoints),
                       "offline_on_the_same_cycles": _metrics(aligned), "window_starts_s": starts,
                       "relative_difference": difference}
        compared = difference
        if live.applied:
            # The power chain alone: offline with each κ1 from the sample the live motor_power
            # applied it to (a lagging scheduler's setpoints act late: bag/profile.py).
            timed = offline(live.applied)
            compared = got.relative_difference(timed)
            out["live"].update({
                "offline_with_the_live_setpoint_timing": _metrics(timed),
                "relative_difference_with_the_live_setpoint_timing": compared,
                "setpoints_late": sum(1 for x in live.lateness_s if x > 0),
                "setpoint_lateness_max_s": max(live.lateness_s, default=0.0)})
        worst = max(compared[k] for k in ("energy_j", "power_var_w2"))
        out["live"]["agrees_within_2_percent"] = bool(worst < 0.02)
    if args.out is not None:
        if args.out.exists():
            raise CliError(f"{args.out} already exists (nothing is overwritten)")
        from fish_twin.cli.plots import plot_profile
        plot_profile(run, profile, fixed, args.out)
        out["out"] = str(args.out)
    emit(out)
    return 0


def _range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected MIN:MAX in N m, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise argparse.ArgumentTypeError(f"need 0 <= MIN < MAX, got {text!r}")
    return lo, hi


def add_profile_command(sub: Any) -> None:
    """Register ``profile`` on the ``fish-twin`` subparsers."""
    p = sub.add_parser("profile", help="a mission profile with a variable-stiffness AES vs the best fixed AES",
                       description="Runs a frequency profile (ramps and steps) through the live layer with a "
                                   "rate-limited κ1*(f) schedule, and with the best fixed AES for the same "
                                   "profile; --bag compares a recording of the live graph.")
    p.add_argument("--profile", required=True, metavar="T:F,...",
                   help="seconds:Hz knots, ramps between them, a repeated time is a step, e.g. 0:2,4:2,6:8")
    add_pes(p)
    p.add_argument("--schedule-frequencies", type=value_list, default=value_list("1:10:0.25"), metavar="LIST",
                   help="grid of the κ1*(f) schedule [Hz] (default 1:10:0.25, as stiffness_scheduler)")
    p.add_argument("--time-constant", type=positive_float, default=0.26, metavar="S",
                   help="actuator time constant: crosses its range in S seconds (default 0.26)")
    p.add_argument("--hysteresis", type=nonnegative_float, default=0.02, help="relative band (default 0.02)")
    p.add_argument("--publish-period", type=positive_float, default=0.01, metavar="S",
                   help="least time between setpoints (default 0.01)")
    p.add_argument("--aes-range", type=_range, metavar="MIN:MAX", help="actuator range [N m] (default: the "
                   "schedule's lowest bound to its highest κ1*)")
    p.add_argument("--rate", type=positive_float, default=1000.0, metavar="HZ", help="command rate (default 1000)")
    p.add_argument("--window-cycles", type=int, default=6, help="cycles per statistics window (default 6)")
    p.add_argument("--duration", type=positive_float, metavar="S", help="default: the profile's last knot")
    p.add_argument("--skip", type=nonnegative_float, default=2.0, metavar="S",
                   help="leave out the start-up from rest (default 2 s)")
    p.add_argument("--bag", type=Path, metavar="BAG", help="a recording of the live graph on the same profile")
    p.add_argument("--out", type=Path, metavar="PNG", help="plot f(t), κ1(t) and P_m(t)")
    add_model_options(p)
    p.set_defaults(handler=cmd_profile)
