"""Cost of the live stream layer per command message: the drive estimator alone, the whole tail
integrator (estimator + RK4 substeps + loads), motor power and the power window — the work
tail_dynamics and motor_power do per message — for a clean 1 kHz stream, a jittered 1 kHz
stream (±0.3 ms) and a 100 Hz stream (±3 ms). Side by side in one run; peak traced memory.

    python bench/bench_streams.py [--seconds 10] [--json FILE]
"""

from __future__ import annotations

import argparse
import math
import time
import tracemalloc
from typing import Any

import numpy as np
from bench_common import save_report

from fish_twin.live.command import Command, DriveTrack
from fish_twin.live.motor_from_tail import MotorFromTail
from fish_twin.live.power_window import PowerWindow
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.params import load_params
from fish_twin.model.stiffness import aes_stiffness, pes_stiffness
from fish_twin.paths import config_file


def stream(rate_hz: float, seconds: float, jitter_s: float) -> list[Command]:
    rng = np.random.default_rng(1)
    w = 2 * math.pi * 6.0
    return [Command(1000.0 + k / rate_hz + jitter_s * (2 * rng.random() - 1), motor_angle=(w * k / rate_hz)
                    % (2 * math.pi), motor_speed=w) for k in range(int(rate_hz * seconds))]


def per_message_us(fn: Any, commands: list[Command]) -> float:
    t0 = time.perf_counter()
    for c in commands:
        fn(c)
    return 1e6 * (time.perf_counter() - t0) / len(commands)


def run_streams(params: Any, seconds: float) -> dict[str, Any]:
    """Per-message cost of the three streams for one parameter file."""
    k2, k1 = float(pes_stiffness(params, 0.8e-3)), float(aes_stiffness(params, 0.4e-3))
    report: dict[str, Any] = {}
    for name, rate, jitter in (("1 kHz clean", 1000.0, 0.0), ("1 kHz ±0.3 ms", 1000.0, 3e-4),
                               ("100 Hz ±3 ms", 100.0, 3e-3)):
        cmds = stream(rate, seconds, jitter)
        track = DriveTrack(params)
        integ = TailIntegrator(params, k2)
        motor, window = MotorFromTail(params), PowerWindow(6, aes_stiffness=k1, pes_stiffness=k2)

        def node_work(c: Command, integ: TailIntegrator = integ, motor: MotorFromTail = motor,
                      window: PowerWindow = window) -> None:
            s = integ.push(c)
            if s is not None:
                ld = s.loads
                m = motor.sample(c.stamp_s, float(ld.theta1), float(ld.theta1_rate), float(ld.joint_torque), k1)
                window.add(c.stamp_s, m.phase, m.a, m.b, m.power, m.omega)
        row = {"estimator_us": per_message_us(track.push, cmds),
               "tail_integrator_us": per_message_us(TailIntegrator(params, k2).push, cmds),
               "tail_and_motor_power_us": per_message_us(node_work, cmds)}
        report[name] = row
        print(f"{name:>14}: estimator {row['estimator_us']:6.1f} µs/msg   tail integrator (incl. estimator) "
              f"{row['tail_integrator_us']:6.1f} µs/msg   + motor power and window "
              f"{row['tail_and_motor_power_us']:6.1f} µs/msg")
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json")
    args = ap.parse_args()
    report: dict[str, Any] = {}
    files = (("default", config_file("fish.yaml")), ("printed model", config_file("fish_printed_model.yaml")))
    for label, path in files:
        params = load_params(path)
        print(f"{label}: {path.name} (hydrodynamics {params.model.hydrodynamics.value})")
        report[label] = run_streams(params, args.seconds)
    params = load_params()
    k2 = float(pes_stiffness(params, 0.8e-3))
    tracemalloc.start()
    integ = TailIntegrator(params, k2)
    for c in stream(1000.0, 2.0, 3e-4):
        integ.push(c)
    report["peak_traced_memory_kib"] = tracemalloc.get_traced_memory()[1] / 1024
    tracemalloc.stop()
    print(f"peak traced memory of 2 s of 1 kHz through the integrator: {report['peak_traced_memory_kib']:.0f} KiB")
    save_report(report, args.json)


if __name__ == "__main__":
    main()
