"""Message-by-message tail integration for the live twin (the per-step API of MODEL.md §3).

:class:`TailIntegrator` consumes reel commands one at a time and integrates the free row M7
from the previous command's stamp to the new one with RK4 substeps, through the same
right-hand side as the batch integrator (evaluated by :class:`~fish_twin.model.tail_scalar.ScalarTail`,
the same formulas on floats), on the drive estimated from the stream
(:class:`~fish_twin.live.command.DriveTrack`). Substeps keep ω_n h ≤ FIN_STEP_LIMIT and the
fin drag's damping rate × h ≤ ``_DRAG_STEP`` (quadratic drag is stiff at high relative speed),
so the state stays finite for any stream the track accepts. The tail starts from rest (PES
unbent, fin still).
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

__all__ = ["TailIntegrator", "TailSample"]

_MIN_STEP_S = 1e-7
"""Smallest substep tried before the integration is declared failed [s]."""

_DRAG_STEP = 0.5
"""Largest substep as (fin drag damping rate) × h: RK4's stability limit is ≈ 2.8."""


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
        """Advance the tail to ``cmd``'s stamp.

        Raises :class:`~fish_twin.live.command.CommandRejected` (state untouched) for a command the
        stream cannot accept. None when the command defines no drive yet (a first motor angle
        without a speed).
        """
        event = self.track.push(cmd)
        if event is StreamEvent.PENDING:
            return None
        if event is StreamEvent.STARTED:
            drive = self.track.drive_at(cmd.stamp_s)
            state = TailState(float(drive.q1), 0.0)
            self._end = fin_drive(drive)
        else:
            state, drive = self._integrate(*self.track.interval())
        q2, v2 = float(state.q2), float(state.q2_rate)
        if not (math.isfinite(q2) and math.isfinite(v2)):
            # Integrator health guard: never publish a diverged state; restart from rest.
            self.track.reset()
            raise FloatingPointError(f"tail state diverged (q2 = {q2}, q2_rate = {v2}); restarting from rest")
        self.state = TailState(q2, v2)
        return TailSample(cmd.stamp_s, drive, self.state,
                          tail_loads(self.tc, self.pes_stiffness, drive, q2, v2), event is StreamEvent.STARTED)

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
