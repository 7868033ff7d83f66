"""The live integrator's float path (model/tail_scalar.py) against the generic functions: the same bits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fish_twin.live.command import Command
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.kinematics import drive_from_motor
from fish_twin.model.params import ChordLength, FishParams
from fish_twin.model.tail import (
    FinDrive,
    TailConstants,
    TailState,
    fin_acceleration,
    fin_drag_rate,
    fin_drive,
    rk4_step,
)
from fish_twin.model.tail_scalar import ScalarTail

CASES = [("morison", "constant", 0.0), ("reactive", "constant", 0.0), ("reactive", "arc", 0.0),
         ("morison", "arc", 2e-3), ("reactive", "constant", 2e-3)]


def _fish(morison_params: FishParams, reactive_params: FishParams, hydro: str, chord: str,
          damping: float) -> FishParams:
    base = morison_params if hydro == "morison" else reactive_params
    return base.replace(**{"model.chord_length": ChordLength(chord), "spine.pes_damping": damping})


def _drives(p: FishParams, rng: np.random.Generator, n: int) -> list[tuple[float, float, float]]:
    """Motor (φm, ω, α) samples, including the chord's Taylor branch (q1 → 0 at φm = 0, π)."""
    out = [(0.0, 40.0, 0.0), (math.pi, 40.0, 300.0), (1e-6, 60.0, -50.0)]
    out += [(float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(-600, 600)), float(rng.uniform(-1e4, 1e4)))
            for _ in range(n)]
    return out


@pytest.mark.parametrize(("hydro", "chord", "damping"), CASES)
def test_each_function_gives_the_generic_result_to_the_last_bit(
        morison_params: FishParams, reactive_params: FishParams, hydro: str, chord: str, damping: float) -> None:
    p = _fish(morison_params, reactive_params, hydro, chord, damping)
    tc = TailConstants.from_params(p)
    k2 = 1.31
    scalar = ScalarTail(p, tc, k2)
    rng = np.random.default_rng(3)
    drives = _drives(p, rng, 200)
    fds: list[FinDrive] = []
    for phi, w, acc in drives:
        fd = fin_drive(drive_from_motor(phi, w, p, acc))
        assert scalar.fin_drive(phi, w, acc) == fd
        fds.append(fd)
    for k in range(len(fds) - 2):
        q, v, h = float(rng.normal(0, 0.5)), float(rng.normal(0, 30.0)), float(rng.uniform(1e-5, 2e-3))
        start, mid, end = fds[k], fds[k + 1], fds[k + 2]
        assert scalar.acceleration(start, q, v) == fin_acceleration(tc, k2, start, q, v)
        assert scalar.drag_rate(start, q, v) == fin_drag_rate(tc, start, q, v)
        assert scalar.rk4(q, v, h, start, mid, end) == tuple(rk4_step(tc, k2, TailState(q, v), h, start, mid, end))


def test_the_float_path_sees_the_pes_stiffness_and_the_strips(reactive_params: FishParams,
                                                              morison_params: FishParams) -> None:
    """A check that can fail: κ2 and the hydrodynamics option change the result."""
    fd = fin_drive(drive_from_motor(1.0, 40.0, reactive_params, 0.0))
    reactive = ScalarTail(reactive_params, TailConstants.from_params(reactive_params), 1.31)
    assert len(reactive.strips) == reactive_params.reactive.gauss_points > 1
    assert reactive.acceleration(fd, 0.1, 2.0) != ScalarTail(
        reactive_params, TailConstants.from_params(reactive_params), 10.51).acceleration(fd, 0.1, 2.0)
    assert len(ScalarTail(morison_params, TailConstants.from_params(morison_params), 1.31).strips) == 1


def test_the_live_integrator_follows_a_jittered_stream_as_the_generic_path(reactive_params: FishParams) -> None:
    """The integrator's inner loop rebuilt from the generic functions ends on the same state, bit for bit."""
    p = reactive_params
    rng = np.random.default_rng(5)
    w = 2 * math.pi * 6.0
    cmds = [Command(10.0 + k * 1e-3 + 3e-4 * float(rng.uniform(-1, 1)), motor_angle=(w * k * 1e-3) % (2 * math.pi),
                    motor_speed=w) for k in range(1500)]
    live = TailIntegrator(p, 1.31)
    samples = [live.push(c) for c in cmds]
    reference = TailIntegrator(p, 1.31)
    tc = reference.tc
    state = TailState(0.0, 0.0)
    previous_end: FinDrive | None = None
    for c, s in zip(cmds, samples, strict=True):
        if s is None:
            continue
        track = reference.track
        event = track.push(c)
        if s.restarted:
            drive = track.drive_at(c.stamp_s)
            state, previous_end = TailState(float(drive.q1), 0.0), fin_drive(drive)
        else:
            assert event.value == "continued"
            t0, t1 = track.interval()
            t, start = t0, previous_end
            assert start is not None
            while t1 - t > 1e-12:            # the loop the integrator ran before, on the generic functions
                drag = fin_drag_rate(tc, start, float(state.q2), float(state.q2_rate))
                h_max = min(reference.max_step_s, 0.5 / drag) if drag > 0.0 else reference.max_step_s
                n = max(1, math.ceil((t1 - t) / h_max - 1e-9))
                h = (t1 - t) / n
                end_t = t1 if n == 1 else t + h
                mid = fin_drive(track.drive_at(t + 0.5 * h))
                end = fin_drive(track.drive_at(end_t))
                state = rk4_step(tc, 1.31, state, h, start, mid, end)
                start, t = end, end_t
            previous_end = start
        assert (s.state.q2, s.state.q2_rate) == (state.q2, state.q2_rate)
    assert samples[-1] is not None and abs(samples[-1].state.q2) > 1e-3
