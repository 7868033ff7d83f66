"""Message-by-message tail integration for the live twin (the per-step API of MODEL.md §3).

:class:`TailIntegrator` consumes reel commands one at a time and integrates the free row M7
from the previous command's stamp to the new one with RK4 substeps, through the same
right-hand side as the batch integrator (evaluated by :class:`~fish_twin.model.tail_scalar.ScalarTail`,
the same formulas on floats), on the drive estimated from the stream
(:class:`~fish_twin.live.command.DriveTrack`). Substeps keep ω_n h ≤ FIN_STEP_LIMIT and the
fin drag's damping rate × h ≤ ``_DRAG_STEP`` (quadratic drag is stiff at high relative speed),
so the state stays finite for any stream the track accepts. The tail starts from rest (PES
unbent, fin still).

A stalled sender leaves holes in the stamps (a controller stamping at publish time that paused
for 150 ms, then sent its backlog). The tail moves through a hole all the same, on the drive
extrapolated over it; :meth:`TailIntegrator.push_filled` also returns the states inside an
interval longer than ``FILL_AFTER`` stream periods, one per period, so what follows the tail
(motor power, its statistics windows, a bag) sees the motion the twin integrated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fish_twin.live.command import Command, DriveTrack, StreamEvent
from fish_twin.model.kinematics import Drive
from fish_twin.model.params import FishParams
from fish_twin.model.tail import (
    FinDrive,
    TailConstants,
    TailLoads,
    TailState,
    fin_drive,
    max_fin_step,
    tail_loads,
)
from fish_twin.model.tail_scalar import ScalarTail

__all__ = ["FILL_AFTER", "TailIntegrator", "TailSample"]

_MIN_STEP_S = 1e-7
"""Smallest substep tried before the integration is declared failed [s]."""

_DRAG_STEP = 0.5
"""Largest substep as (fin drag damping rate) × h: RK4's stability limit is ≈ 2.8."""

FILL_AFTER = 4.0
"""An interval between commands longer than this many stream periods is a hole: states are filled in."""

_MAX_FILL = 500
"""Most states filled into one interval (the spacing widens beyond it)."""


@dataclass(frozen=True)
class TailSample:
    """The tail at one command stamp: time [s], drive, free state and loads."""

    stamp_s: float
    drive: Drive
    state: TailState
    loads: TailLoads
    restarted: bool


class TailIntegrator:
    """Integrate the tail between consecutive command stamps.

    Parameters
    ----------
    params : FishParams
        The fish.
    pes_stiffness : float
        κ2 [N m].
    max_step_s : float
        Largest RK4 substep [s]; 0 picks ω_n h ≤ FIN_STEP_LIMIT.
    max_gap_s : float
        A longer gap between commands restarts the tail from rest [s].
    """

    def __init__(self, params: FishParams, pes_stiffness: float, *, max_step_s: float = 0.0,
                 max_gap_s: float = 0.5) -> None:
        self.params = params
        self.pes_stiffness = pes_stiffness
        self.tc = TailConstants.from_params(params)
        self._scalar = ScalarTail(params, self.tc, pes_stiffness)
        self.max_step_s = max_step_s if max_step_s > 0 else float(max_fin_step(self.tc, pes_stiffness))
        self.track = DriveTrack(params, max_gap_s=max_gap_s)
        self.state = TailState(0.0, 0.0)
        self.substeps = 0
        self._end: FinDrive | None = None      # the drive at the newest command (start of the next step)

    def reset(self) -> None:
        """Forget the stream; the next command restarts the tail from rest."""
        self.track.reset()
        self._end = None

    def push(self, cmd: Command) -> TailSample | None:
        """Advance the tail to ``cmd``'s stamp; its sample there.

        Raises :class:`~fish_twin.live.command.CommandRejected` (state untouched) for a command the
        stream cannot accept. None when the command defines no drive yet (a first motor angle
        without a speed).
        """
        samples = self.push_filled(cmd, 0.0)
        return samples[-1] if samples else None

    def push_filled(self, cmd: Command, spacing_s: float) -> list[TailSample]:
        """Advance the tail to ``cmd``'s stamp; the samples of the interval, oldest first.

        The last sample is at the command's stamp. Before it, when the interval since the previous
        command is longer than ``FILL_AFTER`` × ``spacing_s`` [s] (the stream's period; 0 = never),
        the states at evenly spaced instants inside it, about ``spacing_s`` apart (at most
        ``_MAX_FILL`` of them). Empty when the command defines no drive yet. Raises as :meth:`push`,
        and :class:`FloatingPointError` if the integration diverged (the tail restarts from rest).
        """
        event = self.track.push(cmd)
        if event is StreamEvent.PENDING:
            return []
        if event is StreamEvent.STARTED:
            drive = self.track.drive_at(cmd.stamp_s)
            self._end = fin_drive(drive)
            self._settle(TailState(float(drive.q1), 0.0))
            return [self._sample(cmd.stamp_s, drive, restarted=True)]
        t0, t1 = self.track.interval()
        n = 1
        if spacing_s > 0.0 and t1 - t0 > FILL_AFTER * spacing_s:
            n = min(round((t1 - t0) / spacing_s), _MAX_FILL + 1)
        out: list[TailSample] = []
        substeps = 0
        t = t0
        for k in range(1, n + 1):
            end = t1 if k == n else t0 + (t1 - t0) * k / n
            state, drive = self._integrate(t, end)
            substeps += self.substeps
            self._settle(state)
            out.append(self._sample(end if k < n else cmd.stamp_s, drive, restarted=False))
            t = end
        self.substeps = substeps
        return out

    def _settle(self, state: TailState) -> None:
        """Take ``state`` as the tail's, or raise FloatingPointError (the track restarts) if not finite."""
        q2, v2 = float(state.q2), float(state.q2_rate)
        if not (math.isfinite(q2) and math.isfinite(v2)):
            # Integrator health guard: never publish a diverged state; restart from rest.
            self.track.reset()
            raise FloatingPointError(f"tail state diverged (q2 = {q2}, q2_rate = {v2}); restarting from rest")
        self.state = TailState(q2, v2)

    def _sample(self, stamp_s: float, drive: Drive, *, restarted: bool) -> TailSample:
        q2, v2 = float(self.state.q2), float(self.state.q2_rate)
        return TailSample(stamp_s, drive, self.state, tail_loads(self.tc, self.pes_stiffness, drive, q2, v2),
                          restarted)

    def _integrate(self, t0: float, t1: float) -> tuple[TailState, Drive]:
        """RK4 from t0 to t1 [s] on the newest drive estimate; the state and the drive at t1.

        The drive at t0 is the previous interval's end (so the drive is continuous where the
        estimate moved with the new command); substeps are sized as the module says.
        """
        q2, v2 = float(self.state.q2), float(self.state.q2_rate)
        track, scalar = self.track, self._scalar
        t = t0
        start = self._end if self._end is not None else fin_drive(track.drive_at(t0))
        substeps = 0
        shrink = 1.0
        drive = track.drive_at(t1)
        end_of_interval = fin_drive(drive)
        try:
            while t1 - t > 1e-12:
                drag = scalar.drag_rate(start, q2, v2)
                h_max = shrink * (min(self.max_step_s, _DRAG_STEP / drag) if drag > 0.0 else self.max_step_s)
                n = max(1, math.ceil((t1 - t) / h_max - 1e-9))
                h = (t1 - t) / n
                end_t = t1 if n == 1 else t + h
                mid = scalar.fin_drive(*track.motion_at(t + 0.5 * h))
                end = end_of_interval if n == 1 else scalar.fin_drive(*track.motion_at(end_t))
                q_new, v_new = scalar.rk4(q2, v2, h, start, mid, end)
                # The drag stiffens within the step when the drive is violent: if the end state is
                # too stiff for this step (or not finite), redo it smaller. Checked only near the
                # limit or after a jump of the fin's speed (in normal running neither happens).
                suspicious = drag * h > 0.2 * _DRAG_STEP or abs(v_new) > 4.0 * abs(v2) + 10.0
                if not (math.isfinite(q_new) and math.isfinite(v_new)) or (
                        suspicious and h > _MIN_STEP_S and scalar.drag_rate(end, q_new, v_new) * h > 4.0 * _DRAG_STEP):
                    if h <= _MIN_STEP_S:
                        raise ValueError(f"no stable step down to {_MIN_STEP_S:g} s")
                    shrink *= 0.25
                    continue
                q2, v2, start, t = q_new, v_new, end, end_t
                shrink = min(1.0, 2.0 * shrink)
                substeps += 1
        except (ValueError, OverflowError, ZeroDivisionError) as exc:   # math on a diverged state
            self.track.reset()
            self._end = None
            raise FloatingPointError(f"tail integration failed ({exc}); restarting from rest") from None
        self._end = start
        self.substeps = substeps
        return TailState(q2, v2), drive
