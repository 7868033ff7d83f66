"""Message-by-message tail integration for the live twin (the per-step API of MODEL.md §3).

:class:`TailIntegrator` consumes reel commands one at a time and integrates the free row M7
from the previous command's stamp to the new one with fixed RK4 substeps, through the same
right-hand side as the batch integrator. The tail starts from rest (PES unbent, fin still).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fish_twin.live.command import Command, DriveTrack
from fish_twin.model.kinematics import Drive
from fish_twin.model.params import FishParams
from fish_twin.model.tail import (
    FinDrive,
    TailConstants,
    TailLoads,
    TailState,
    fin_drive,
    max_fin_step,
    rk4_step,
    tail_loads,
)

__all__ = ["TailIntegrator", "TailSample"]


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
    params : fish parameters
    pes_stiffness : κ2 [N m]
    max_step_s : largest RK4 substep [s]; 0 picks ω_n h ≤ 0.25
    max_gap_s : a longer gap between commands restarts the tail from rest
    """

    def __init__(self, params: FishParams, pes_stiffness: float, *, max_step_s: float = 0.0,
                 max_gap_s: float = 0.5) -> None:
        self.params = params
        self.pes_stiffness = pes_stiffness
        self.tc = TailConstants.from_params(params)
        self.max_step_s = max_step_s if max_step_s > 0 else float(max_fin_step(self.tc, pes_stiffness))
        self.track = DriveTrack(params, max_gap_s=max_gap_s)
        self.state = TailState(0.0, 0.0)
        self.substeps = 0
        self._end: FinDrive | None = None
        self._end_stamp: float | None = None

    def _rest(self, drive: Drive) -> TailState:
        return TailState(float(drive.q1), 0.0)

    def reset(self) -> None:
        """Forget the stream; the next command restarts the tail from rest."""
        self.track.reset()

    def push(self, cmd: Command) -> TailSample | None:
        """Advance the tail to ``cmd``'s stamp.

        Raises :class:`~fish_twin.live.command.CommandRejected` (state untouched) for a command the
        stream cannot accept. None when the command defines no drive yet (a first motor angle
        without a speed).
        """
        fresh = self.track.last_stamp is None
        if not self.track.push(cmd):
            return None
        restarted = fresh or self.track.restarted
        if restarted:
            drive = self.track.drive_at(cmd.stamp_s)
            state = self._rest(drive)
            self._end = None
        else:
            t0, t1 = self.track.interval()
            n = max(1, math.ceil((t1 - t0) / self.max_step_s - 1e-9))
            h = (t1 - t0) / n
            state = self.state
            try:
                # The drive at t0 was the previous step's end drive (cached), else computed.
                start = self._end if self._end_stamp == t0 and self._end is not None else fin_drive(
                    self.track.drive_at(t0))
                for k in range(n):
                    t = t0 + k * h
                    mid = fin_drive(self.track.drive_at(t + 0.5 * h))
                    drive = self.track.drive_at(t1 if k == n - 1 else t + h)
                    end = fin_drive(drive)
                    state = rk4_step(self.tc, self.pes_stiffness, state, h, start, mid, end)
                    start = end
                self._end, self._end_stamp = end, t1
            except (ValueError, OverflowError, ZeroDivisionError) as exc:   # math on a diverged state
                self.track.reset()
                raise FloatingPointError(f"tail integration failed ({exc}); restarting from rest") from None
            self.substeps = n
        q2, v2 = float(state.q2), float(state.q2_rate)
        if not (math.isfinite(q2) and math.isfinite(v2)):
            # Integrator health guard: never publish a diverged state; restart from rest.
            self.track.reset()
            raise FloatingPointError(f"tail state diverged (q2 = {q2}, q2_rate = {v2}); restarting from rest")
        self.state = TailState(q2, v2)
        return TailSample(cmd.stamp_s, drive, self.state,
                          tail_loads(self.tc, self.pes_stiffness, drive, q2, v2), restarted)
