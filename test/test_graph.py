"""The full node graph in subprocesses, in its own domain: rates, live statistics against the
offline model, tune and apply, refused parameters, clean shutdown with no orphans."""

from __future__ import annotations

import itertools
import os
import time

import pytest
from sensor_msgs.msg import JointState

from fish_twin.client import TwinClient
from fish_twin.model.analysis import tune
from fish_twin.model.params import FishParams
from fish_twin.model.steady_state import periodic_steady_state
from fish_twin.model.stiffness import VarianceQuadratic
from fish_twin.nodes.qos import reliable_qos
from fish_twin.runtime.launcher import GRACE_S

from .graph_process import alive, running_graph
from .ros_helpers import header_stamp_ns, until_done_or_stalled

pytestmark = [pytest.mark.ros, pytest.mark.timeout(180)]


def test_live_graph_matches_the_offline_model(params: FishParams, domain: int) -> None:
    with running_graph(domain, "--frequency", "6") as graph, TwinClient() as twin:
        twin.wait_until_ready(timeout_s=60)
        twin.wait_for_stats(count=2, timeout_s=60)               # past the start-up transient

        # Topic rates (1 kHz configured): publish counters from each node's /diagnostics over
        # ~4 s (this test process does not subscribe to the 1 kHz topics, so it does not load
        # the 2-core machine), and one topic received here directly as a delivery check.
        counters = {"reel_commander": ("commands_sent", ["reel/command"]),
                    "tail_dynamics": ("commands_accepted", ["tail/joint_states", "tail/wrench"]),
                    "motor_power": ("samples", ["motor/state", "motor/power", "aes/energy"])}
        assert twin.spin_until(lambda: all(twin.node_status(n) for n in counters), 15)
        first = {n: twin.node_status(n)[-1] for n in counters}
        assert twin.spin_until(lambda: all(twin.node_status(n)[-1][0] >= first[n][0] + 4.0 for n in counters), 15)
        for node, (key, topics) in counters.items():
            (t0, _, v0), (t1, _, v1) = first[node], twin.node_status(node)[-1]
            rate = (int(v1[key]) - int(v0[key])) / (t1 - t0)
            assert rate == pytest.approx(1000.0, rel=0.10), (node, topics, rate)
        # Delivery to another process, by stamps (independent of when this process gets CPU):
        # every 1 ms command stamp of a 2 s span arrives here on motor/state. A span in which the
        # commander itself stalled over 200 ms (it then restarts its grid: a clean local run saw a
        # 220 ms gap, 219 "lost before tail_dynamics") is not the chain's loss: the next one is taken.
        # A reader history of 60 s: this process takes the messages in Python, and under load it falls
        # seconds behind what its DDS reader has received (beside two CPU hogs 4.3 s at the median,
        # 14 s at most); a keep-last history of 5 s then overwrote the oldest (1712 messages in
        # ~15 s came). Taken serialized, the stamp read from the CDR header (4-byte encapsulation,
        # then int32 sec, uint32 nanosec), which spares this process deserializing each one.
        stamps: list[int] = []
        sub = twin.node.create_subscription(JointState, "/fish/motor/state", lambda data: stamps.append(
            header_stamp_ns(data)), reliable_qos(depth=60_000), raw=True)
        assert twin.spin_until(lambda: sub.get_publisher_count() > 0 and len(stamps) > 500, 20)

        def stalls() -> int:
            return int(twin.node_status("reel_commander")[-1][2]["stalls"])
        for _ in range(3):
            stalls_before, s0 = stalls(), stamps[-1] + 500_000_000
            # Given the time while this process catches up (a clean CI run: not there in 20 s).
            assert until_done_or_stalled(
                twin.spin_until, lambda s0=s0: bool(stamps) and stamps[-1] > s0 + 2_100_000_000,
                lambda: len(stamps)), (len(stamps), stamps[-1] - s0)
            twin.spin_until(lambda: False, 1.2)                 # the commander's next report
            if stalls() == stalls_before:
                break
        def in_span() -> list[int]:
            return sorted(s for s in stamps if s0 <= s < s0 + 2_000_000_000)
        span = in_span()
        # Reliable delivery is eventual: on a loaded machine (a CI run's graph lagged 119 ms p50, 788 ms
        # p99, and 1752 of the 2000 had come) the rest may still be on their way; they are waited for.
        arrived = len(span)
        if len(span) < 1998:
            until_done_or_stalled(twin.spin_until, lambda: len(in_span()) >= 1998, lambda: len(stamps), costly=True)
            span = in_span()
        tail, motor = twin.node_status("tail_dynamics")[-1][2], twin.node_status("motor_power")[-1][2]
        where = {"commands lost before tail_dynamics": tail["commands_missing"],
                 "tail states lost before motor_power": motor["tail_states_missing"],
                 "refused": {k: v for k, v in {**tail, **motor}.items() if k.startswith("refused_")},
                 "commander stalls": stalls(), "arrived when counted": arrived,
                 "gaps here [ms]": [round((b - a) * 1e-6) for a, b in itertools.pairwise(span)
                                    if b - a > 1_500_000][:10]}
        print(f"delivery: {len(span)} of 2000 stamps of the span, {arrived} when first counted")
        assert len(span) == pytest.approx(2000, abs=2), (len(span), where)
        twin.node.destroy_subscription(sub)

        # Live statistics against the offline model at the same parameters.
        stats = twin.wait_for_stats(count=1, timeout_s=30)
        traj = periodic_steady_state(params, 6.0, params.pes_stiffness)
        a, b = traj.power_split()
        quad = VarianceQuadratic.from_samples(a[0], b[0])
        k1 = params.aes_stiffness
        assert stats.aes_stiffness == pytest.approx(k1)
        assert stats.power_mean == pytest.approx(float((a + k1 * b).mean()), rel=0.02)
        assert stats.power_var == pytest.approx(float(quad.variance(k1)), rel=0.02)

        # tune: κ1* against the offline closed form; apply: the next window at the predicted optimum.
        offline = tune(params, 6.0, params.pes_stiffness, traj=traj)
        report = twin.tune()
        assert report["source"] == "live"
        assert report["aes_stiffness_optimal"] == pytest.approx(offline.aes_stiffness_optimal, rel=0.02)
        applied = twin.apply()["applied_aes_stiffness"]
        assert applied == pytest.approx(offline.stock_stiffness, rel=1e-12)
        after = twin.wait_for_stats(count=1, timeout_s=30)
        while after.aes_stiffness != applied:
            after = twin.wait_for_stats(count=1, timeout_s=30)
        assert after.power_var == pytest.approx(offline.stock_variance, rel=0.05)

        # Out-of-range parameters are refused and the old values stay.
        for node, values in (("reel_commander", {"frequency_hz": 100.0}), ("motor_power", {"aes_stiffness": -1.0}),
                             ("tail_dynamics", {"command_timeout_s": "never"})):
            (ok, reason), = twin.set_parameters(node, values)
            assert not ok and reason, (node, values)
        assert twin.get_parameters("reel_commander", ["frequency_hz"]) == [6.0]
        assert twin.get_parameters("motor_power", ["aes_stiffness"]) == [applied]

        pids = [pid for p in graph.pids.values() for pid in p]
        assert len(pids) == 4
        # The client leaves before the graph stops: destroying its publishers while the stopping nodes'
        # departures are being processed can deadlock Fast DDS 2.14 (eProsima/Fast-DDS#6502; docs/robustness.md).
        twin.close()
        code = graph.stop()
    assert code == 0, graph.output()
    # Every node exits 0, but one that ended itself at its teardown deadline (a CI run under Kilted,
    # motor_power). Never the launcher's SIGKILL.
    out = graph.output()
    codes = graph.node_exit_codes()
    assert set(codes) == {"reel_commander", "tail_dynamics", "motor_power", "stiffness_tuner"}, codes
    # Every node's final counters reach the launcher's output before it reports the stop.
    stopped = out.index("[run_twin] stopped;")
    for final in ("reel_commander sent", "tail_dynamics accepted", "motor_power published"):
        assert 0 <= out.find(final) < stopped, (final, out[-2000:])
    assert not [pid for pid in pids if alive(pid)]
    assert os.environ["ROS_DOMAIN_ID"] == str(domain)


def test_launcher_stops_everything_on_sigterm(domain: int) -> None:
    import signal

    with running_graph(domain, "--frequency", "2") as graph:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()
        pids = [pid for p in graph.pids.values() for pid in p]
        t0 = time.monotonic()
        graph.proc.send_signal(signal.SIGTERM)
        code = graph.proc.wait(10)
        elapsed = time.monotonic() - t0
    assert code == 0
    assert elapsed < GRACE_S + 1.5, f"stop took {elapsed:.2f} s"   # the grace, then SIGKILL
    assert not [pid for pid in pids if alive(pid)]
