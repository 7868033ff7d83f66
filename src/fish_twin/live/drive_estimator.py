"""The motor's motion (φm, ω, α) estimated from a real command stream (MODEL.md §2).

What the twin assumes about a command stream:

- The drive is a smooth motor motion φm(t): constant speed, or speed that changes over many
  command periods (ramps, steps smoothed by the motor's own inertia). The reel follows by M1.
- Each command is a *noisy sample* of that motion at its stamp: the stamp may jitter around the
  instant the values belong to (a controller stamping at publish time, a bridge from a
  microcontroller), by up to a good fraction of the command period. Values (angles, rates) are
  accurate; their timing is not.
- Any subset of the joint fields may come: motor angle and/or speed, reel angle and/or rate.

The estimator is an extended Kalman filter of x = (φm unwrapped [rad], ω [rad/s], α [rad/s²])
with a constant-acceleration model driven by white jerk (spectral density ``jerk_density``
[rad²/s⁵]). Angle measurements carry the stamp jitter as noise: R = σ_v² + (σ_t · rate)², where
the jitter σ_t [s] is learnt from the innovations (covariance matching, averaged over the last
500 messages), so a clean stream is
followed exactly and a jittery one is smoothed. Runs of large innovations (a real change of
speed the model did not predict) inflate the covariance so the filter re-acquires, unless the
stream's own rates still agree with the estimate: then the angles are off because their stamps
are late: clipped (and learnt as jitter), or skipped beyond 10σ (a stalled publisher sending
its backlog at once). A backlog lasts no longer than a stall the stream survives
(``max_late_s``): angles off for longer mean that the estimate's phase is, and it is re-acquired
(its angle made uncertain, its speed kept). Rates are fused before the angles of the same
command: at constant speed they do not depend on the stamp's timing. The drive
between two commands is the posterior's polynomial, so φ, ω and α are mutually consistent:
raw stamps are never differentiated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fish_twin.model.kinematics import reel_from_motor_angle

__all__ = ["DriveEstimate", "DriveEstimator"]

TWO_PI = 2.0 * math.pi


def _times(p: list[list[float]], hrow: tuple[float, float, float]) -> tuple[float, float, float]:
    """P hᵀ for the 3×3 covariance P and a measurement row h (written out: this runs per command)."""
    h0, h1, h2 = hrow
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = p
    return a0 * h0 + a1 * h1 + a2 * h2, b0 * h0 + b1 * h1 + b2 * h2, c0 * h0 + c1 * h1 + c2 * h2


@dataclass(frozen=True)
class DriveEstimate:
    """The motor's estimated motion at ``stamp_s`` [s]: φm unwrapped [rad], ω [rad/s], α [rad/s²]."""

    stamp_s: float
    angle: float
    speed: float
    acceleration: float

    def at(self, t: float) -> tuple[float, float, float]:
        """(φm, ω, α) at time ``t`` [s] on the estimate's constant-acceleration polynomial."""
        d = t - self.stamp_s
        return (self.angle + d * (self.speed + 0.5 * d * self.acceleration),
                self.speed + d * self.acceleration, self.acceleration)


class DriveEstimator:
    """Extended Kalman filter of (φm, ω, α) from command samples (see the module docstring).

    Parameters
    ----------
    eccentric_ratio : float
        a = d1/d2 of M1 (for reel measurements).
    jerk_density : float
        Process noise: white jerk spectral density [rad²/s⁵]. Larger follows speed changes
        faster; smaller smooths more.
    value_noise : float
        Noise floor of an angle value [rad] (and of a rate value, relative to |ω|).
    max_late_s : float
        Longest run [s of stamps] of angles taken for late stamps (a backlog): beyond it the
        estimate's phase is re-acquired. The stream's own gap limit (a longer stall restarts it).
    """

    _OUTLIER = 16.0          # normalised innovation squared of a 4σ outlier
    _RUN = 3                 # consecutive same-signed outliers that mean a real change (covariance inflated)
    _MEMORY = 500            # messages the learnt noise averages over (1 s at 500 Hz)
    _FAR = 100.0             # 10σ: an angle this far off while the rates agree is a late stamp, skipped

    def __init__(self, eccentric_ratio: float, *, jerk_density: float = 1.0, value_noise: float = 1e-7,
                 max_late_s: float = 0.5) -> None:
        self.a = eccentric_ratio
        self.max_late_s = max_late_s
        self.q = jerk_density
        self.value_noise = value_noise
        self.x: list[float] | None = None
        self.p = [[0.0] * 3 for _ in range(3)]
        self.t = 0.0
        self.jitter_var = 1e-10           # σ_t² [s²], learnt
        self.rate_var = 1e-10             # relative rate noise σ_r² (rate values), learnt
        self._learnt = {"angle": 0, "rate": 0}  # innovations averaged into each noise so far
        self._runs: dict[str, tuple[float, int]] = {}
        self._rate_seen = -math.inf            # time of the last rate measurement [s]
        self._rate_consistent = False          # whether it agreed with the estimate
        self._period = 1e-3               # typical time between updates [s], learnt
        self.inflations = 0
        self.late_stamps = 0               # angle measurements skipped as late stamps
        self.phase_reacquisitions = 0      # angle runs the late-stamp rule could not explain
        self._late_since: float | None = None   # stamp [s] of the first angle of the current skipped run

    @property
    def ready(self) -> bool:
        """True once the state is initialised (after the first command that fixes φm and ω)."""
        return self.x is not None

    @property
    def jitter_s(self) -> float:
        """The learnt stamp jitter σ_t [s] (rms)."""
        return math.sqrt(self.jitter_var)

    @property
    def angle_sigma(self) -> float:
        """Posterior standard deviation of φm [rad]."""
        return math.sqrt(max(self.p[0][0], 0.0))

    def estimate(self) -> DriveEstimate:
        """The posterior at the last update."""
        assert self.x is not None
        return DriveEstimate(self.t, self.x[0], self.x[1], self.x[2])

    def reset(self) -> None:
        """Forget the stream (the learnt jitter is kept: it belongs to the source)."""
        self.x = None
        self._runs.clear()
        self._late_since = None

    def start(self, t: float, angle: float, speed: float, *, angle_sigma: float, speed_sigma: float) -> None:
        """Initialise at ``t`` [s] with φm [rad] and ω [rad/s] and their uncertainties; α = 0 ± 100 rad/s²."""
        self.x = [angle, speed, 0.0]
        self.t = t
        self.p = [[angle_sigma**2, 0.0, 0.0], [0.0, speed_sigma**2, 0.0], [0.0, 0.0, 1e4]]
        self._runs.clear()
        self._late_since = None

    def predict(self, t: float) -> None:
        """Advance the state and covariance to ``t`` [s] (t ≥ the last update)."""
        assert self.x is not None
        h = t - self.t
        if h <= 0.0:
            return
        self._period += 0.05 * (min(h, 1.0) - self._period)
        phi, w, acc = self.x
        self.x = [phi + h * (w + 0.5 * h * acc), w + h * acc, acc]
        # F P Fᵀ + Q with F = [[1, h, h²/2], [0, 1, h], [0, 0, 1]] and white-jerk Q, written out (P symmetric).
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = self.p
        h2 = 0.5 * h * h
        q = self.q
        hh = h * h
        f00 = p00 + 2.0 * h * p01 + 2.0 * h2 * p02 + hh * p11 + 2.0 * h * h2 * p12 + h2 * h2 * p22
        f01 = p01 + h * p11 + h2 * p12 + h * (p02 + h * p12 + h2 * p22)
        f02 = p02 + h * p12 + h2 * p22
        f11 = p11 + 2.0 * h * p12 + hh * p22
        f12 = p12 + h * p22
        q00, q01, q02 = q * hh * hh * h / 20.0, q * hh * hh / 8.0, q * hh * h / 6.0
        q11, q12, q22 = q * hh * h / 3.0, q * hh / 2.0, q * h
        self.p = [[f00 + q00, f01 + q01, f02 + q02], [f01 + q01, f11 + q11, f12 + q12],
                  [f02 + q02, f12 + q12, p22 + q22]]
        self.t = t

    def _update(self, innovation: float, hrow: tuple[float, float, float], noise: float,
                channel: str, rate: float) -> None:
        """One scalar measurement update with Jacobian row ``hrow`` and noise variance ``noise``.

        ``channel`` is "angle" or "rate" (whose noise is learnt), ``rate`` [rad/s] the
        measurement's own rate of change (angles) or scale (rates).
        """
        assert self.x is not None
        p = self.p
        ph = _times(p, hrow)
        hph = hrow[0] * ph[0] + hrow[1] * ph[1] + hrow[2] * ph[2]
        s = hph + noise
        if not s > 0.0 or not math.isfinite(s):
            # Rounding made the covariance indefinite (very precise measurements): re-seed it.
            self.p = p = [[max(abs(p[i][i]), 1e-12) if i == j else 0.0 for j in range(3)] for i in range(3)]
            ph = _times(p, hrow)
            hph = hrow[0] * ph[0] + hrow[1] * ph[1] + hrow[2] * ph[2]
            s = hph + max(noise, 1e-18)
        outlier = innovation * innovation > self._OUTLIER * s
        if channel == "rate":
            self._rate_seen, self._rate_consistent = self.t, not outlier
        run_sign, run = self._runs.get(channel, (0.0, 0))
        sign = math.copysign(1.0, innovation)
        run = run + 1 if outlier and sign == run_sign else (1 if outlier else 0)
        self._runs[channel] = (sign, run)
        # Angles off while the stream's own rates agree with the estimate: late stamps (a stalled
        # publisher sending its backlog), not a change of speed. Those are only clipped.
        timing = channel == "angle" and self._rate_consistent and self.t - self._rate_seen < 0.1
        # Far: beyond 10σ, and more than a command period's motion (a backlog is at least a
        # period late; a clean stream's σ is so small that a few mrad are 10σ).
        far = (run >= self._RUN and timing and innovation * innovation > self._FAR * s
               and abs(innovation) > abs(rate) * self._period)
        if far and self._late():
            self.late_stamps += 1          # a stalled source's backlog: the angle says nothing about φm(t)
            return
        if channel == "angle":
            self._late_since = None
        if far or (run >= self._RUN and not timing):
            # A run of same-signed outliers is a change the model did not predict (a speed step):
            # make the state that uncertain, then take the measurement in full. Far off for longer
            # than a backlog lasts, with the rates agreeing: the estimate's phase is off (angles
            # fused first after the start once left it 2.8 rad away); only the phase is widened.
            self._inflate(channel, innovation, hrow, phase_only=far)
            self._runs[channel] = (0.0, 0)
            if far:
                self.phase_reacquisitions += 1
            else:
                self.inflations += 1
            p = self.p
            ph = _times(p, hrow)
            s = hrow[0] * ph[0] + hrow[1] * ph[1] + hrow[2] * ph[2] + noise
        else:
            # Learn the measurement noise (covariance matching on innovations clipped at 4σ).
            # An exponential mean whose memory grows from 100 messages to _MEMORY (a clipped
            # innovation can raise the noise only so far, so a short memory first lets it climb).
            excess = max(min(innovation * innovation, self._OUTLIER * s) - hph, 0.0)
            if rate > 1e-9:
                n = self._learnt[channel] = self._learnt[channel] + 1
                gain = 1.0 / min(n + 100, self._MEMORY)
                if channel == "angle":
                    self.jitter_var = max(self.jitter_var + gain * (excess / (rate * rate) - self.jitter_var), 1e-14)
                else:
                    self.rate_var = max(self.rate_var + gain * (excess / (rate * rate) - self.rate_var), 1e-14)
            if outlier:
                # A lone outlier (a late stamp): limit its pull to 4σ (Huber).
                innovation = math.copysign(4.0 * math.sqrt(s), innovation)
        h0, h1, h2 = ph
        k0, k1, k2 = h0 / s, h1 / s, h2 / s
        x = self.x
        self.x = [x[0] + k0 * innovation, x[1] + k1 * innovation, x[2] + k2 * innovation]
        # P − K (HP) (symmetric: K (HP) = ph phᵀ / s), with a positive diagonal against rounding.
        n01, n02, n12 = p[0][1] - k0 * h1, p[0][2] - k0 * h2, p[1][2] - k1 * h2
        self.p = [[max(p[0][0] - k0 * h0, 1e-30), n01, n02], [n01, max(p[1][1] - k1 * h1, 1e-30), n12],
                  [n02, n12, max(p[2][2] - k2 * h2, 1e-30)]]

    def _late(self) -> bool:
        """Whether an angle far off the estimate can still be a late stamp.

        Only while the run of them is no longer than ``max_late_s`` [s]: a stall's backlog (a
        longer stall restarts the stream).
        """
        if self._late_since is None:
            self._late_since = self.t
        return self.t - self._late_since <= self.max_late_s

    def _inflate(self, channel: str, innovation: float, hrow: tuple[float, float, float], *,
                 phase_only: bool = False) -> None:
        """Widen the covariance so that ``innovation`` is plausible (after a run of outliers).

        ``phase_only``: the angle's variance alone (the speed agrees with the estimate).
        """
        p = self.p
        if channel == "angle":
            gain = abs(hrow[0]) if abs(hrow[0]) > 1e-3 else 1e-3
            dphi = innovation / gain
            p[0][0] += dphi * dphi
            if phase_only:
                return
            p[1][1] += (dphi / (self._RUN * self._period)) ** 2
        else:
            gain = abs(hrow[1]) if abs(hrow[1]) > 1e-3 else 1e-3
            p[1][1] += (innovation / gain) ** 2
        p[2][2] += 1e4

    def update_motor_angle(self, angle: float) -> None:
        """Fuse a motor angle [rad] (any branch: unwrapped against the prediction)."""
        assert self.x is not None
        z = angle + TWO_PI * round((self.x[0] - angle) / TWO_PI)
        w = abs(self.x[1])
        self._update(z - self.x[0], (1.0, 0.0, 0.0), self.value_noise**2 + self.jitter_var * w * w, "angle", w)

    def update_motor_speed(self, speed: float) -> None:
        """Fuse a motor speed ω [rad/s]."""
        assert self.x is not None
        scale = max(abs(speed), 1e-3)
        self._update(speed - self.x[1], (0.0, 1.0, 0.0), self.rate_var * scale * scale, "rate", scale)

    def update_reel_angle(self, reel_angle: float) -> None:
        """Fuse a reel angle φD [rad] (M1: φD = asin(a sin φm))."""
        assert self.x is not None
        predicted, d1, _ = reel_from_motor_angle(self.x[0], self.a)
        rate = abs(float(d1) * self.x[1])
        self._update(reel_angle - float(predicted), (float(d1), 0.0, 0.0),
                     self.value_noise**2 + self.jitter_var * rate * rate, "angle", rate)

    def update_reel_rate(self, reel_rate: float) -> None:
        """Fuse a reel rate φ̇D [rad/s] (= ω dφD/dφm)."""
        assert self.x is not None
        _, d1, d2 = reel_from_motor_angle(self.x[0], self.a)
        d1, d2 = float(d1), float(d2)
        scale = max(abs(self.x[1]) * self.a, 1e-3)
        self._update(reel_rate - d1 * self.x[1], (d2 * self.x[1], d1, 0.0), self.rate_var * scale * scale,
                     "rate", scale)
