"""stiffness_tuner in-process: κ1* from live statistics and from the model, apply through the
parameter service, and clear failures that leave the node running."""

from __future__ import annotations

import pytest
import yaml
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from fish_twin.live.power_window import PowerSource, PowerStats
from fish_twin.model.analysis import tune
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import VarianceQuadratic
from fish_twin.nodes.motor_power import MotorPower, stats_message
from fish_twin.nodes.qos import latched_qos
from fish_twin.nodes.stiffness_tuner import StiffnessTuner

from ..ros_helpers import ros_context, spin_until

pytestmark = pytest.mark.ros


@pytest.fixture
def graph():
    with ros_context() as (context, executor, _):
        tuner = StiffnessTuner(context=context)
        power = MotorPower(context=context)
        peer = Node("probe", context=context)
        stats_pub = peer.create_publisher(Float64MultiArray, "motor/power_stats", latched_qos())
        optimum: list[Float64] = []
        peer.create_subscription(Float64, "tuner/optimal_aes_stiffness", optimum.append, latched_qos())
        clients = {name: peer.create_client(Trigger, f"stiffness_tuner/{name}") for name in ("tune", "apply")}
        for node in (tuner, power, peer):
            executor.add_node(node)
        assert spin_until(executor, lambda: all(c.service_is_ready() for c in clients.values())
                          and stats_pub.get_subscription_count() > 0)

        def call(name: str) -> Trigger.Response:
            future = clients[name].call_async(Trigger.Request())
            assert spin_until(executor, future.done, timeout_s=30)
            return future.result()
        yield tuner, power, stats_pub, optimum, call, executor


def offline_stats(params, f: float, k2: float) -> tuple[PowerStats, float]:
    traj = periodic_steady_state(params, f, k2)
    a, b = traj.power_split()
    q = VarianceQuadratic.from_samples(a[0], b[0])
    k1 = params.aes_stiffness
    stats = PowerStats(power_mean=float(a.mean()), power_var=float(q.variance(k1)), power_min=0.0, power_max=1.0,
                       a_mean=float(a.mean()), a_var=float(q.var_a), b_var=float(q.var_b), ab_cov=float(q.cov_ab),
                       aes_stiffness=k1, frequency_hz=f, cycles=6.0, window_start_s=1.0, window_duration_s=6 / f,
                       pes_stiffness=k2, power_source=PowerSource.MODEL)
    return stats, float(q.unconstrained_optimum)


def test_live_tune_and_apply(params, graph) -> None:
    tuner, power, stats_pub, optimum, call, executor = graph
    first = call("tune")
    assert not first.success and "no motor/power_stats" in first.message
    stats, k_star = offline_stats(params, 6.0, params.pes_stiffness)
    stats_pub.publish(stats_message(stats))
    assert spin_until(executor, lambda: tuner.stats is not None)
    response = call("tune")
    assert response.success, response.message
    report = yaml.safe_load(response.message)
    assert report["source"] == "live"
    assert report["aes_stiffness_optimal"] == pytest.approx(k_star, rel=1e-12)
    model = tune(params, 6.0, params.pes_stiffness)
    assert report["aes_stiffness_min"] == pytest.approx(model.aes_stiffness_min, rel=1e-9)
    assert report["stock_thickness_mm"] == pytest.approx(model.stock_thickness * 1e3)
    assert spin_until(executor, lambda: optimum and optimum[-1].data == pytest.approx(k_star, rel=1e-12))
    applied = call("apply")
    assert applied.success, applied.message
    assert power.installed == pytest.approx(model.stock_stiffness, rel=1e-12)
    assert yaml.safe_load(applied.message)["applied_aes_stiffness"] == power.installed


def test_model_source_and_failures(params, graph) -> None:
    tuner, _, stats_pub, _, call, executor = graph
    tuner.set_parameters([Parameter("source", value="model"), Parameter("frequency_hz", value=4.0),
                          Parameter("pes_stiffness", value=2.57)])
    report = yaml.safe_load(call("tune").message)
    assert report["source"] == "model"
    assert report["aes_stiffness_optimal"] == pytest.approx(tune(params, 4.0, 2.57).aes_stiffness_optimal, rel=1e-12)
    tuner.set_parameters([Parameter("source", value="live"), Parameter("objective", value="peak-to-peak")])
    stats, _ = offline_stats(params, 6.0, params.pes_stiffness)
    stats_pub.publish(stats_message(stats))
    assert spin_until(executor, lambda: tuner.stats is not None)
    refused = call("tune")
    assert not refused.success and "peak-to-peak" in refused.message
    bad = Float64MultiArray(data=[1.0, 2.0])
    stats_pub.publish(bad)
    assert spin_until(executor, lambda: tuner.diagnostics.refused["bad_stats"] == 1)
    assert not tuner.set_parameters([Parameter("source", value="oracle")])[0].successful
    assert tuner.get_parameter("source").value == "live"


def test_tune_service_reports_the_model_intervals(params, graph) -> None:
    """``interval: true``: ~/tune adds the 95 % intervals tune_intervals gives for the same condition."""
    from fish_twin.model.tune_interval import tune_intervals

    tuner, _, _, _, call, _ = graph
    tuner.set_parameters([Parameter("source", value="model"), Parameter("frequency_hz", value=6.0),
                          Parameter("pes_stiffness", value=10.51), Parameter("interval", value=True)])
    response = call("tune")
    assert response.success, response.message
    got = yaml.safe_load(response.message)["interval_95"]
    want = tune_intervals(params, 6.0, 10.51)
    assert got["of"] == "model"
    for key in ("aes_stiffness_optimal", "max_frequency_hz"):
        assert got[key]["low_95"] == pytest.approx(want[key]["low_95"], rel=1e-9)
        assert got[key]["low_95"] < got[key]["value"] < got[key]["high_95"]
    assert got["stock_thickness_mm_range"] == want["stock_thickness_mm_range"]
