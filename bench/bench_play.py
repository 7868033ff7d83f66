"""Benchmark of bag_player's pacing: how late after its recorded time each message goes out.

1. In-process (the player and nothing else subscribed): a 1 kHz ``simulate --bag`` bag of --seconds
   (its reel/command played, the 9 other topics read past), played as the node does (messages read
   ahead by a thread, the collector frozen after start-up) and, alternately in the same run, with the
   bag read in the publishing thread (``PREFETCH = 0``) and without the freeze, --rounds each.
   Lateness of every message (wall time after its publish call less its due time): p50, p99, max,
   and how many over 1 ms and 10 ms.
2. The whole graph (``run_twin.py --play BAG --record``), once: the player's own counters from its
   done line, with tail_dynamics, motor_power and the recorder on the same 2 cores.

Usage: python bench/bench_play.py [--seconds 20] [--rounds 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import gc
import re
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from bench_common import running_graph, save_report

from fish_twin.bag.simulate import write_simulated_bag
from fish_twin.model.params import load_params
from fish_twin.runtime.domains import claim_domain


def play_in_process(bag: Path, freeze: bool, prefetch: bool) -> dict[str, Any]:
    """Play ``bag`` with a BagPlayer in this process; the lateness of each message [ms]."""
    from rclpy.parameter import Parameter
    from test.ros_helpers import ros_context, spin_until

    import fish_twin.nodes.bag_player as module

    real_freeze, real_prefetch = module.gc.freeze, module.PREFETCH
    lags: list[float] = []
    with ros_context() as (context, executor, _):
        if not freeze:
            module.gc.freeze = lambda: None         # type: ignore[assignment]
        if not prefetch:
            module.PREFETCH = 0
        try:
            player = module.BagPlayer(context=context, namespace="/bench", parameter_overrides=[
                Parameter("bag", value=str(bag)), Parameter("exit_when_done", value=False)])
            for pub in player._pubs:
                if pub is None:
                    continue
                publish = pub.publish

                def timed(raw: bytes, publish: Any = publish, player: Any = player) -> None:
                    publish(raw)
                    lags.append(time.monotonic() - player._pacer.due_s(player.position_ns))
                pub.publish = timed
            executor.add_node(player)
            assert spin_until(executor, lambda: player.done, 600)
        finally:
            module.gc.freeze, module.PREFETCH = real_freeze, real_prefetch
            gc.unfreeze()
    a = np.asarray(lags) * 1e3
    return {"variant": variant_name(freeze, prefetch), "freeze": freeze, "prefetch": prefetch,
            "messages": int(a.size), "p50_ms": float(np.median(a)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()), "over_1ms": int((a > 1).sum()),
            "over_10ms": int((a > 10).sum())}


def variant_name(freeze: bool, prefetch: bool) -> str:
    return "as shipped" if freeze and prefetch else "read inline" if freeze else "no freeze" if prefetch else "neither"


def play_in_graph(bag: Path, tmp: Path) -> dict[str, Any]:
    claim = claim_domain(10, 101)
    try:
        with running_graph(claim.domain, "--play", str(bag), "--record", str(tmp / "rec")) as graph:
            done = graph.wait_for_line(r"play done:", 600)
            graph.wait_for_line(r"\[run_twin\] stopped", 120)
    finally:
        claim.release()
    if done is None:
        raise SystemExit("the graph's player did not finish:\n" + graph.output()[-3000:])
    m = re.search(r"(\d+) messages of (\d+).*?; (\d+) over 1 ms after due, (\d+) over 10 ms, latest ([\d.]+) ms",
                  done)
    assert m, done
    played, total, over1, over10, latest = m.groups()
    return {"messages": int(played), "of": int(total), "over_1ms": int(over1), "over_10ms": int(over10),
            "max_ms": float(latest)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    report: dict[str, Any] = {"seconds": args.seconds}
    with tempfile.TemporaryDirectory(prefix="fish_twin_bench_play_") as tmp_name:
        tmp = Path(tmp_name)
        bag = tmp / "sim"
        fish = load_params()
        write_simulated_bag(fish, bag, frequency_hz=6.0, duration_s=args.seconds, aes_stiffness=fish.aes_stiffness,
                            pes_stiffness=fish.pes_stiffness)
        rows = []
        variants = [(True, True), (True, False), (False, True)]
        for r in range(args.rounds):
            for freeze, prefetch in (variants if r % 2 == 0 else variants[::-1]):
                row = play_in_process(bag, freeze, prefetch)
                rows.append(row)
                print(f"in process, {row['variant']:>11}: {row['messages']} messages, lateness "
                      f"p50 {row['p50_ms']:.3f} ms, p99 {row['p99_ms']:.3f} ms, max {row['max_ms']:.1f} ms; "
                      f"{row['over_1ms']} over 1 ms, {row['over_10ms']} over 10 ms", flush=True)
        report["in_process"] = rows
        report["graph"] = play_in_graph(bag, tmp)
        g = report["graph"]
        print(f"graph: {g['messages']} of {g['of']} messages; {g['over_1ms']} over 1 ms, {g['over_10ms']} over 10 ms, "
              f"max {g['max_ms']:.1f} ms")
    report["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory of this process: {report['peak_rss_mib']:.0f} MiB")
    save_report(report, args.json)


if __name__ == "__main__":
    sys.exit(main())
