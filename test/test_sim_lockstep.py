"""Simulated time in lockstep: nothing lost at any factor, the same bag twice, the recorder kept up.

``run_twin.py --sim`` runs the commander in lockstep with tail_dynamics, motor_power and (with
``--record``) the recorder: a command goes out only within ``lockstep_window_s`` of the slowest
consumer's acknowledgement. Before lockstep, 20× lost ~90 % of the commands without a word.
"""

from __future__ import annotations

import os
import re
import signal
import struct
from pathlib import Path

import numpy as np
import pytest

from fish_twin.bag.analyze import open_reader
from fish_twin.client import TwinClient
from fish_twin.interfaces import DIAGNOSTICS, SIM_ACK
from fish_twin.live.command import Command
from fish_twin.live.motor_from_tail import MotorFromTail
from fish_twin.live.power_window import PowerWindow
from fish_twin.live.tail_integrator import TailIntegrator
from fish_twin.model.kinematics import reel_from_motor
from fish_twin.model.params import FishParams
from fish_twin.runtime.shm_clean import held_port_mutexes

from .graph_process import alive, running_graph

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]


def run_sim(domain: int, bag: Path, factor: str, seconds: float) -> str:
    with running_graph(domain, "--sim", "--real-time-factor", factor, "--sim-duration", str(seconds),
                       "--record", str(bag), "--frequency", "6") as graph:
        assert graph.wait_for_line(r"sim run complete", 120), graph.output()
        assert graph.proc.wait(60) == 0, graph.output()
        return graph.output()


def counter(output: str, pattern: str) -> int:
    m = re.search(pattern, output)
    assert m, (pattern, output[-3000:])
    return int(m.group(1))


def messages(bag: Path) -> dict[str, list[bytes]]:
    reader, _ = open_reader(bag)
    out: dict[str, list[bytes]] = {}
    skip = {DIAGNOSTICS.name, "/clock", SIM_ACK.resolve("/fish")}
    try:
        for conn, _, raw in reader.messages():
            if conn.topic not in skip:
                out.setdefault(conn.topic, []).append(bytes(raw))
    finally:
        reader.close()
    return out


SECONDS = 6.0
"""Simulated seconds of each run (stamps 1 ms, 2 ms, …)."""


@pytest.fixture(scope="module")
def max_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One run as fast as it goes, shared by the loss test and the repeat test: (bag, launcher output)."""
    from .ros_helpers import private_domain

    bag = tmp_path_factory.mktemp("sim_max") / "bag"
    return bag, run_sim(private_domain(), bag, "max", SECONDS)


@pytest.mark.parametrize("factor", ["20", "max"])
def test_nothing_is_lost_and_the_recorder_keeps_up(params: FishParams, domain: int, tmp_path: Path,
                                                     factor: str, request: pytest.FixtureRequest) -> None:
    seconds = SECONDS
    if factor == "max":
        bag, output = request.getfixturevalue("max_run")
    else:
        bag = tmp_path / "bag"
        output = run_sim(domain, bag, factor, seconds)
    n = round(seconds * 1000)                              # stamps 1 ms, 2 ms, …, 6 s
    assert counter(output, r"reel_commander sent (\d+) commands") == n
    assert counter(output, r"tail_dynamics accepted (\d+) commands") == n
    assert counter(output, r"tail_dynamics accepted \d+ commands, (\d+) missing") == 0
    assert counter(output, r"motor_power published (\d+) samples") == n
    factor_seen = float(re.search(r"×([\d.]+) \(requested", output).group(1))
    print(f"achieved ×{factor_seen:.2f} (requested {factor})")
    if factor != "max" and factor_seen < 0.9 * float(factor):   # out of reach: said once, in the log
        assert output.count(f"below the requested ×{factor}") == 1, output[-3000:]
    recorded = messages(bag)
    # The graph's numbers are the live layer's, run offline on the same commands (bit for bit).
    integrator, motor = TailIntegrator(params, params.pes_stiffness), MotorFromTail(params)
    window = PowerWindow(6, aes_stiffness=params.aes_stiffness, pes_stiffness=params.pes_stiffness)
    omega = 2 * np.pi * 6.0
    powers = []
    for k in range(1, n + 1):
        t = (k * 1_000_000) * 1e-9                         # as the nodes see their stamps
        phi = (omega * ((k - 1) * 1_000_000) * 1e-9) % (2 * np.pi)  # φm = 0 at the first command
        reel = reel_from_motor(phi, omega, params.transmission.eccentric_ratio)
        s = integrator.push(Command(t, motor_angle=phi, motor_speed=omega, reel_angle=float(reel.angle),
                                    reel_rate=float(reel.rate)))
        if s is None:
            continue
        m = motor.sample(t, float(s.loads.theta1), float(s.loads.theta1_rate), float(s.loads.joint_torque),
                         params.aes_stiffness)
        powers.append(m.power)
        window.add(t, m.phase, m.a, m.b, m.power, m.omega)
    live_power = [struct.unpack_from("<d", raw, 4)[0] for raw in recorded["/fish/motor/power"]]
    for topic in ("/fish/reel/command", "/fish/tail/joint_states", "/fish/motor/state", "/fish/motor/power"):
        # motor/power has no stamp: where its first and last recorded values sit in the offline
        # series says whether a shortfall is at the start or at the stop.
        where = [powers.index(v) if v in powers else -1 for v in live_power[:1] + live_power[-1:]]
        assert len(recorded[topic]) == n, (topic, len(recorded[topic]), "motor/power first/last at", where)
    assert np.allclose(live_power, powers, rtol=1e-12, atol=1e-12)


def test_two_runs_give_the_same_bag(max_run: tuple[Path, str], domain: int, tmp_path: Path) -> None:
    run_sim(domain, tmp_path / "b", "max", SECONDS)
    a, b = messages(max_run[0]), messages(tmp_path / "b")
    assert sorted(a) == sorted(b)
    for topic in a:
        assert a[topic] == b[topic], topic


def test_a_killed_consumer_pauses_the_graph_and_its_replacement_resumes_without_a_gap(
        domain: int, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    seconds = 8.0
    with running_graph(domain, "--sim", "--real-time-factor", "2", "--sim-duration", str(seconds),
                       "--record", str(bag), "--respawn") as graph, TwinClient() as twin:
        assert graph.wait_for_line(r"all nodes ready", 60), graph.output()

        def samples() -> int:
            status = twin.node_status("motor_power")
            return int(status[-1][2]["samples"]) if status else 0
        assert twin.spin_until(lambda: samples() > 1500, 60), graph.output()[-2000:]
        victim = graph.pids["motor_power"][-1]
        os.kill(victim, signal.SIGKILL)
        assert graph.wait_for_line(r"lockstep consumer motor_power silent", 10), graph.output()[-2000:]
        assert twin.spin_until(lambda: len(graph.pids["motor_power"]) == 2, 20), graph.output()[-2000:]
        assert graph.wait_for_line(r"resuming after", 30), graph.output()[-2000:]
        if not graph.wait_for_line(r"sim run complete", 60):
            # Say where the chain stopped: does the respawned motor_power get tail states, whose
            # acks are missing, is a shared-memory port mutex left held (CI failed here 3 times).
            status = {n: (twin.node_status(n)[-1][2] if twin.node_status(n) else None)
                      for n in ("motor_power", "tail_dynamics", "bag_recorder")}
            pytest.fail(f"no sim run complete 60 s after the resume; diagnostics {status}; held port "
                        f"mutexes (port, owned) {held_port_mutexes()}\n{graph.output()[-3000:]}")
        twin.spin_until(lambda: False, 1.5)          # the recorder's last report
        twin_status = twin.node_status("bag_recorder")
        assert graph.proc.wait(60) == 0, graph.output()[-3000:]
    assert not alive(victim)
    reader, _ = open_reader(bag)
    stamps = []
    try:
        for conn, _, raw in reader.messages():
            if conn.topic == "/fish/motor/state":
                sec, nanosec = struct.unpack_from("<iI", raw, 4)
                stamps.append(sec * 10**9 + nanosec)
    finally:
        reader.close()
    n = round(seconds * 1000)
    unique = sorted(set(stamps))
    assert unique == [k * 1_000_000 for k in range(1, n + 1)], "a gap in motor/state"
    # The replacement repeats what was published but not acked (at most one burst); the
    # recorder drops those repeats, so the bag has each stamp once.
    assert len(stamps) == len(unique)
    repeats = [int(v.get("sim_repeats_dropped", 0)) for _, _, v in twin_status]
    print(f"repeats dropped by the recorder: {max(repeats, default=0)}")
