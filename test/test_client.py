"""TwinClient's service calls against a slow server in another process's place (its own context here)."""

from __future__ import annotations

import threading
import time

import pytest
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from fish_twin.client import TwinClient, TwinError

from .ros_helpers import private_domain, ros_context

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


class SlowTuner:
    """``/fish/stiffness_tuner/tune`` (and ``apply``): each request answered ``delay_s`` [s] after it came."""

    def __init__(self, context, delay_s: float) -> None:
        self.node = Node("stiffness_tuner", namespace="/fish", context=context)
        self.requests = 0
        self.delay_s = delay_s
        group = ReentrantCallbackGroup()         # requests overlap (each sleeps), as in a loaded server's queue
        self.node.create_service(Trigger, "stiffness_tuner/tune", self._on_tune, callback_group=group)
        self.node.create_service(Trigger, "stiffness_tuner/apply", self._on_tune, callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=8, context=context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def _on_tune(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.requests += 1
        time.sleep(self.delay_s)
        response.success, response.message = True, "{aes_stiffness_optimal: 4.0}"
        return response


@pytest.mark.parametrize("delay_s", [0.0, 1.5])
def test_an_answer_slower_than_an_attempt_still_counts(delay_s: float, monkeypatch) -> None:
    # Before, each 5 s attempt dropped the one before: a server that always took longer than an
    # attempt (a loaded machine) was never heard, whatever the timeout. Here attempts of 1 s, 1.5 s answers.
    domain = private_domain()
    with ros_context(domain) as (context, _, _):
        server = SlowTuner(context, delay_s)
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
        with TwinClient() as twin:
            twin.wait_until_ready(30)
            t0 = time.monotonic()
            report = twin._trigger(twin._tune, 10.0, attempt_s=1.0)
            took = time.monotonic() - t0
        server.executor.shutdown()
    assert report == {"aes_stiffness_optimal": 4.0}
    assert took < 10.0
    # Requests re-sent while unanswered (client.RESEND_AFTER_S): one for a prompt server, two or three
    # for one answering after 1.5 s (0.5 + 1.0 s passed before the first answer came).
    assert server.requests == (1 if delay_s == 0.0 else pytest.approx(2.5, abs=0.5))


def test_a_server_that_never_answers_times_out_with_a_clear_error(monkeypatch) -> None:
    domain = private_domain()
    with ros_context(domain) as (context, _, _):
        server = SlowTuner(context, 4.0)
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
        with TwinClient() as twin:
            twin.wait_until_ready(30)
            with pytest.raises(TwinError, match=r"did not answer within 2\.5 s"):
                twin._trigger(twin._tune, 2.5, attempt_s=1.0)
        server.executor.shutdown()
