"""Mission profiles: the motor angle is the exact integral of 2π f(t) through ramps and steps."""

from __future__ import annotations

import math

import pytest
from scipy.integrate import quad

from fish_twin.model.design import MissionError
from fish_twin.model.mission_profile import FrequencyProfile

PROFILE = FrequencyProfile.parse("0:2,3:2,5:8,8:8,8:4,11:4,11:6,14:6,16:2,19:2")


@pytest.mark.parametrize("t", [0.0, 0.7, 3.0, 4.1, 7.99, 8.0, 8.5, 12.0, 15.3, 19.0, 25.0])
def test_the_phase_is_the_integral_of_the_frequency(t: float) -> None:
    knots = [k for k in PROFILE.times_s if k < t]
    integral = sum(quad(PROFILE.frequency_at, a, b)[0] for a, b in zip([0.0, *knots], [*knots, t], strict=True)
                   if b > a)
    assert PROFILE.phase_at(t) == pytest.approx(2 * math.pi * integral, rel=1e-12, abs=1e-12)


def test_ramps_steps_and_holds() -> None:
    assert PROFILE.frequency_at(4.0) == pytest.approx(5.0)          # halfway up the 2 → 8 Hz ramp
    assert PROFILE.frequency_at(8.0) == 4.0                          # a step takes the later value
    assert PROFILE.frequency_at(7.999999) == pytest.approx(8.0)
    assert PROFILE.frequency_at(100.0) == 2.0                        # holds after the last knot
    assert FrequencyProfile.parse("6").frequency_at(3.0) == 6.0


def test_dwell_weights_are_the_time_spent() -> None:
    mission = PROFILE.dwell(bin_hz=0.5)
    share = dict(zip(mission.frequencies_hz, mission.weights, strict=True))
    assert sum(mission.weights) == pytest.approx(1.0)
    # 8 Hz: the 3 s hold and the top quarter-bin of the 3 Hz/s ramp; 4 Hz: the 3 s hold and a
    # whole 0.5 Hz bin of both ramps (3 Hz/s up, 2 Hz/s down)
    assert share[8.0] == pytest.approx((3.0 + 0.25 / 3.0) / 19, rel=0.01)
    assert share[4.0] == pytest.approx((3.0 + 0.5 / 3.0 + 0.5 / 2.0) / 19, rel=0.01)


@pytest.mark.parametrize("text", ["", "0:2,1", "1:2,2:3", "0:2,2:3,1:4", "0:-1", "0:2,1:nan", "a:b", "0:40"])
def test_bad_profiles_are_refused_with_a_reason(text: str) -> None:
    with pytest.raises(MissionError):
        FrequencyProfile.parse(text)
