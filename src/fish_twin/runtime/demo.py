"""``make demo``: run the twin ~10 s at 6 Hz (0.8 mm PES, 0.4 mm AES), tune, apply, compare.

Starts the graph with the embedded launcher in a private domain, recording a bag, waits for
live power statistics, calls ``stiffness_tuner/tune`` and ``apply``, waits for a window at the
applied stiffness, and prints the power variance before and after beside the offline model's
values, then κ1* recomputed from the recorded bag.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fish_twin.live.power_window import PowerStats
from fish_twin.model.analysis import tune
from fish_twin.model.params import FishParams, load_params
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import VarianceQuadratic, aes_stiffness, pes_stiffness
from fish_twin.paths import REPO_ROOT
from fish_twin.runtime.domains import claim_domain


@dataclass(frozen=True)
class _LiveRun:
    before: dict[str, Any]        # the tune report at the installed 0.4 mm AES
    applied: float                # κ1 applied by ~/apply [N m]
    after: PowerStats             # the first window at the applied stiffness
    elapsed_s: float
    launcher_code: int


def _run_live(frequency_hz: float, domain: int, bag: Path, log_path: Path, pes_stiffness: float) -> _LiveRun:
    """Start the graph (recording ``bag``), tune, apply, wait for a window at the applied κ1, stop."""
    from fish_twin.client import TwinClient

    with log_path.open("w") as log:
        launcher = subprocess.Popen(
            [sys.executable, str(REPO_ROOT / "launch_scripts" / "run_twin.py"), "--domain-id", str(domain),
             "--frequency", str(frequency_hz), "--record", str(bag),
             "--param", "motor_power:aes_thickness_mm:=0.4", "--param", f"motor_power:pes_stiffness:={pes_stiffness}",
             "--param", f"tail_dynamics:pes_stiffness:={pes_stiffness}"],
            stdout=log, stderr=subprocess.STDOUT)
        try:
            with TwinClient() as twin:
                twin.wait_until_ready(timeout_s=60)
                t0 = time.monotonic()
                twin.wait_for_stats(count=3, timeout_s=60)          # past the start-up transient
                before = twin.tune()
                kappa = twin.apply()["applied_aes_stiffness"]
                after = twin.wait_for_stats(count=1, timeout_s=60)
                while abs(after.aes_stiffness - kappa) > 1e-12:
                    after = twin.wait_for_stats(count=1, timeout_s=60)
                elapsed = time.monotonic() - t0
        finally:
            launcher.send_signal(signal.SIGINT)
            launcher.wait(timeout=10)
    return _LiveRun(before, float(kappa), after, elapsed, int(launcher.returncode))


def _print_comparison(run: _LiveRun, fish: FishParams, frequency_hz: float, pes_stiffness: float,
                      installed: float) -> None:
    """The live twin's figures beside the offline model's."""
    traj = periodic_steady_state(fish, frequency_hz, pes_stiffness)
    a, b = traj.power_split()
    quad = VarianceQuadratic.from_samples(a[0], b[0])
    offline = tune(fish, frequency_hz, pes_stiffness, traj=traj)
    before, after, kappa = run.before, run.after, run.applied
    rows = [
        ("κ1* [N m]", before["aes_stiffness_optimal"], offline.aes_stiffness_optimal),
        ("stock thickness [mm]", before["stock_thickness_mm"], offline.stock_thickness * 1e3),
        ("var P_m, AES 0.4 mm [W²]", before["live_power_var"], float(quad.variance(installed))),
        (f"var P_m, applied κ1 = {kappa:.4g} [W²]", after.power_var, float(quad.variance(kappa))),
        ("var P_m, rigid spine [W²]", before["variance_rigid"], offline.variance_rigid),
        ("mean P_m [W]", after.power_mean, float(a[0].mean())),
    ]
    print(f"\n{'quantity':<36}{'live twin':>14}{'offline model':>16}{'rel. diff':>12}")
    for name, live, model in rows:
        print(f"{name:<36}{live:>14.5g}{model:>16.5g}{live / model - 1:>+12.2e}")


def main(argv: Sequence[str] | None = None) -> int:
    """``make demo``: run the twin, tune, apply, compare with the model and the bag; exit code 0 or 1."""
    ap = argparse.ArgumentParser(prog="fish-twin-demo", description=__doc__)
    ap.add_argument("--frequency", type=float, default=6.0)
    ap.add_argument("--out", type=Path, default=REPO_ROOT / "out" / "demo", help="log directory")
    args = ap.parse_args(argv)
    claim = claim_domain(10, 101)          # held until the demo exits
    domain = claim.domain
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    args.out.mkdir(parents=True, exist_ok=True)
    log_path = args.out / "run_twin.log"
    bag = args.out / time.strftime("bag_%Y%m%d_%H%M%S")
    fish = load_params()
    k1_inst = float(aes_stiffness(fish, 0.4e-3))
    k2 = float(pes_stiffness(fish, 0.8e-3))
    print(f"fish_twin demo: {args.frequency:g} Hz, PES 0.8 mm (κ2 = {k2:.4g} N m), "
          f"AES 0.4 mm (κ1 = {k1_inst:.4g} N m); ROS_DOMAIN_ID={domain}; log {log_path}")
    from fish_twin.client import TwinError

    try:
        run = _run_live(args.frequency, domain, bag, log_path, k2)
    except TwinError as exc:
        print(f"demo failed: {exc} (see {log_path})", file=sys.stderr)
        return 1
    _print_comparison(run, fish, args.frequency, k2, k1_inst)
    from fish_twin.bag.analyze import analyze_bag

    recorded = analyze_bag(bag).summary
    print(f"\nrecorded {bag}: {recorded['samples']} samples, {recorded['windows']} windows; κ1* from the bag "
          f"{recorded['aes_stiffness_optimal']:.5g} N m (fish-twin analyze {bag})")
    drop = 1 - run.after.power_var / run.before["live_power_var"]
    print(f"\napplied the {run.before['stock_thickness_mm']:.1f} mm AES: power variance down {100 * drop:.1f} % "
          f"(live, {run.elapsed_s:.1f} s of twin time); launcher exit code {run.launcher_code}")
    return 0 if run.launcher_code == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
