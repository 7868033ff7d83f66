"""The Newton–Euler tail equations equal MODEL.md's printed M6–M8 term for term (constant chord)."""

from __future__ import annotations

import numpy as np
import pytest

from fish_twin.model.kinematics import drive_from_motor
from fish_twin.model.params import FishParams
from fish_twin.model.tail import TailConstants, fin_acceleration, fin_drive, tail_loads


def _printed_model(p: FishParams, k2: float, q1, w1, a1, q2, w2):
    """M6–M8 exactly as printed in MODEL.md §3, written independently of the package."""
    l1p, l2p, rho = p.aes_link, p.fin_link, p.fluid.density
    m1, m2 = l1p.total_mass, l2p.total_mass
    lc1, lc2, l1 = l1p.com_distance, l2p.com_distance, p.spine.aes_length
    i1, i2 = l1p.inertia, l2p.inertia
    dd = m2 * l1 * lc2
    m11 = i1 + m1 * lc1**2 + i2 + m2 * (l1**2 + lc2**2) + 2 * dd * np.cos(q2)
    m12 = i2 + m2 * lc2**2 + dd * np.cos(q2)
    m22 = i2 + m2 * lc2**2
    h = dd * np.sin(q2)

    def e(t):
        return np.array([np.cos(t), np.sin(t)])

    def drag(theta, v, cf_sx, cd_sy):
        r = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        vl = r.T @ v
        return r @ np.array([-0.5 * rho * cf_sx * vl[0] * abs(vl[0]),
                             -0.5 * rho * cd_sy * vl[1] * abs(vl[1])])

    th2, w_th2 = q1 + q2, w1 + w2
    r1, o2 = lc1 * e(q1), l1 * e(q1)
    r2 = o2 + lc2 * e(th2)
    perp = lambda t: np.array([-np.sin(t), np.cos(t)])  # noqa: E731
    v1 = lc1 * w1 * perp(q1)
    v2 = l1 * w1 * perp(q1) + lc2 * w_th2 * perp(th2)
    fd1 = drag(q1, v1, l1p.tangential_drag_area, l1p.normal_drag_area)
    fd2 = drag(th2, v2, l2p.tangential_drag_area, l2p.normal_drag_area)
    cross = lambda a, b: a[0] * b[1] - a[1] * b[0]  # noqa: E731
    big_q1 = cross(r1, fd1) + cross(r2, fd2)
    big_q2 = cross(r2 - o2, fd2)
    q2_acc = (big_q2 - m12 * a1 - h * w1**2 - k2 * (q2 - q1)) / m22          # M7
    tau = m11 * a1 + m12 * q2_acc - h * (2 * w1 * w2 + w2**2) - k2 * (q2 - q1) - big_q1   # M8
    return q2_acc, tau


@pytest.mark.parametrize("phi_m", [0.0, 0.7, 2.0, 4.1])
@pytest.mark.parametrize(("q2", "w2"), [(0.0, 0.0), (0.4, -7.0), (-0.9, 12.0)])
def test_matches_printed_m7_m8(morison_params: FishParams, phi_m: float, q2: float, w2: float) -> None:
    params = morison_params                     # the printed model (hydrodynamics: morison)
    omega, k2 = 2 * np.pi * 5.0, 2.57
    drive = drive_from_motor(phi_m, omega, params)
    tc = TailConstants.from_params(params)
    q2_acc, tau = _printed_model(params, k2, drive.q1, drive.q1_rate, drive.q1_acc, q2, w2)
    assert float(fin_acceleration(tc, k2, fin_drive(drive), q2, w2)) == pytest.approx(q2_acc, rel=1e-12)
    loads = tail_loads(tc, k2, drive, q2, w2)
    assert float(loads.joint_torque) == pytest.approx(tau, rel=1e-11, abs=1e-13)
    assert float(loads.q2_acc) == pytest.approx(q2_acc, rel=1e-12)


def test_reactive_with_one_point_at_com_and_no_reactive_force_is_morison(morison_params: FishParams) -> None:
    """§9 with n = 1 (Gauss point at l2f/2 = l_c2) and m_TE = 0 reduces to the printed model."""
    params = morison_params
    lc2 = params.fin_link.com_distance
    reactive = params.replace(**{"model.hydrodynamics": "morison_reactive", "reactive.gauss_points": 1,
                                 "reactive.fin_length": 2 * lc2, "reactive.trailing_edge_added_mass": 0.0})
    a, b = TailConstants.from_params(params), TailConstants.from_params(reactive)
    drive = drive_from_motor(np.linspace(0, 2 * np.pi, 50), 30.0, params)
    q2, w2 = np.linspace(-0.8, 0.8, 50), np.linspace(10, -10, 50)
    for name, x in tail_loads(a, 1.31, drive, q2, w2)._asdict().items():
        np.testing.assert_allclose(x, getattr(tail_loads(b, 1.31, drive, q2, w2), name),
                                   rtol=1e-12, atol=1e-15, err_msg=name)


def test_lighthill_force_is_axial_and_leaves_the_fin_motion(reactive_params: FishParams) -> None:
    """The reactive force acts along −e2 through O2: q̈2 is unchanged, thrust and τJ1 are not."""
    no_te = reactive_params.replace(**{"reactive.trailing_edge_added_mass": 0.0})
    a, b = TailConstants.from_params(reactive_params), TailConstants.from_params(no_te)
    drive = drive_from_motor(1.0, 40.0, reactive_params)
    la, lb = tail_loads(a, 1.31, drive, 0.3, 5.0), tail_loads(b, 1.31, drive, 0.3, 5.0)
    assert float(la.q2_acc) == float(lb.q2_acc)
    fin = reactive_params.reactive
    c = np.cos(0.3)
    v_lat = (drive.chord * drive.q1_rate * c) + fin.fin_length * (drive.q1_rate + 5.0)
    push = 0.5 * fin.trailing_edge_added_mass * v_lat**2
    th2 = drive.q1 + 0.3
    assert float(la.force_x - lb.force_x) == pytest.approx(-push * np.cos(th2), rel=1e-12)


@pytest.mark.parametrize(("f", "k2"), [(4.0, 1.31), (6.0, 10.51), (2.0, 0.164)])
def test_mean_reactive_thrust_is_half_m_te_mean_v_lat_squared_cos_theta2(reactive_params: FishParams,
                                                                         f: float, k2: float) -> None:
    """§9: T = ½ m_TE v_lat² along −e2; over the steady cycle its x-mean is −½ m_TE ⟨v_lat² cos θ2⟩."""
    from fish_twin.model.steady_state import periodic_steady_state

    no_te = reactive_params.replace(**{"reactive.trailing_edge_added_mass": 0.0})
    with_te = periodic_steady_state(reactive_params, f, k2).loads
    without = periodic_steady_state(no_te, f, k2).loads
    np.testing.assert_allclose(with_te.theta2, without.theta2, atol=1e-12)  # the motion is unchanged
    th1, th2 = np.asarray(with_te.theta1), np.asarray(with_te.theta2)
    chord = reactive_params.spine.aes_length
    v_lat = chord * np.asarray(with_te.theta1_rate) * np.cos(th2 - th1) \
        + reactive_params.reactive.fin_length * np.asarray(with_te.theta2_rate)
    expected = 0.5 * reactive_params.reactive.trailing_edge_added_mass * np.mean(v_lat**2 * np.cos(th2))
    reactive_thrust = float(np.mean(with_te.force_x) - np.mean(without.force_x))
    assert reactive_thrust < 0.0                     # forward
    assert -reactive_thrust == pytest.approx(expected, rel=1e-9)
