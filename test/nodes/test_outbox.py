"""Sim mode's Outbox (fish_twin.nodes.lockstep): a burst's outputs go out together, then one ack."""

from __future__ import annotations

from typing import Any

import pytest

from fish_twin.nodes.lockstep import Outbox

pytestmark = pytest.mark.ros


class Log:
    """Stands for the publishers and the LockstepAck: records the order of what happens."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.events: list[tuple[str, Any]] = []

    def handled(self, stamp_ns: int) -> None:
        self.events.append(("ack", stamp_ns))


class Pub:
    def __init__(self, name: str, log: Log) -> None:
        self.name, self.log = name, log

    def publish(self, msg: Any) -> None:
        self.log.events.append((self.name, msg))


def test_sim_mode_holds_a_burst_then_publishes_in_order_and_acks_the_newest_once() -> None:
    log = Log(enabled=True)
    out = Outbox(log)  # type: ignore[arg-type]
    state, power = Pub("state", log), Pub("power", log)
    for k in (1, 2, 3):
        out.publish(state, k)
        out.publish(power, 10 * k)
        out.handled(k * 1000)
    assert log.events == []                          # nothing before the burst ends
    out.flush()
    assert log.events == [("state", 1), ("power", 10), ("state", 2), ("power", 20), ("state", 3), ("power", 30),
                          ("ack", 3000)]
    out.flush()                                      # an empty burst: nothing, no second ack
    assert len(log.events) == 7


def test_wall_mode_publishes_at_once() -> None:
    log = Log(enabled=False)
    out = Outbox(log)  # type: ignore[arg-type]
    out.publish(Pub("state", log), 1)
    out.handled(1000)
    assert log.events == [("state", 1), ("ack", 1000)]
    out.flush()
    assert len(log.events) == 2
