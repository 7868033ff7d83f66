"""Any stream the drive track accepts keeps the tail finite and physically bounded (issue: bounded integrator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.live.command import Command, CommandRejected
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.params import FishParams

N = 10_000


def random_walk_commands(rng: np.random.Generator, a: float) -> list[Command]:
    """Random-walk stamps (steps 0.01–5 ms, a few back and far jumps) and angles/speeds, any joint mix."""
    out, t, phi, w = [], 10.0, 0.0, 40.0
    for _ in range(N):
        u = rng.random()
        t += rng.uniform(1e-5, 5e-3) if u < 0.97 else (-rng.uniform(0, 0.4) if u < 0.985 else rng.uniform(0.6, 2.0))
        w = float(np.clip(w + rng.normal(0, 30.0), -999.0, 999.0))
        phi = float(np.clip(phi + rng.normal(0, 0.5), -1e5, 1e5))
        reel = float(np.clip(rng.normal(0, 0.4), -math.asin(a), math.asin(a)))
        fields = rng.integers(1, 16)
        out.append(Command(t, motor_angle=phi if fields & 1 else None, motor_speed=w if fields & 2 else None,
                           reel_angle=reel if fields & 4 else None, reel_rate=float(rng.normal(0, 30)) if fields & 8
                           else None))
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("hydro", ["morison", "morison_reactive"])
def test_random_walk_streams_keep_the_tail_bounded(morison_params: FishParams, reactive_params: FishParams,
                                                   seed: int, hydro: str) -> None:
    p = reactive_params if hydro == "morison_reactive" else morison_params
    integ = TailIntegrator(p, p.pes_stiffness)
    accepted, peak = 0, 0.0
    for cmd in random_walk_commands(np.random.default_rng(seed), p.transmission.eccentric_ratio):
        try:
            sample = integ.push(cmd)
        except CommandRejected:
            continue
        if sample is None:
            continue
        accepted += 1
        q2, v2 = float(sample.state.q2), float(sample.state.q2_rate)
        ld = sample.loads
        values = [q2, v2, float(ld.joint_torque), float(ld.force_x), float(ld.theta_s)]
        assert all(math.isfinite(v) for v in values), (cmd, values)
        # Bounded: a random walk of speeds up to the 1000 rad/s the node accepts shakes the fin
        # violently (the PES has no stop), but never more than two turns from the chord, nor faster
        # than ten times the fastest chord rate (~330 rad/s): no explicit-step blow-up.
        peak = max(peak, abs(float(ld.theta1_rate)))
        assert abs(float(ld.theta_s)) < 4 * math.pi, (cmd, values)
        assert abs(v2) < 10 * max(peak, 100.0), (cmd, values)
    assert accepted > N // 2
