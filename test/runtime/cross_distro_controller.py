"""A fish controller written against plain rclpy (no fish_twin import), for the cross-distribution test.

Run with another ROS 2 distribution's python: it publishes ``/fish/reel/command`` best effort at
``RATE`` Hz (motor angle and speed, stamped at publish time), then calls the twin's
``stiffness_tuner/tune`` and ``apply`` and prints one JSON line with what it got.
"""

from __future__ import annotations

import json
import math
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

RATE = 500.0
OMEGA = 2 * math.pi * 6.0


def call(node: Node, name: str, timeout_s: float = 20.0) -> dict[str, object]:
    client = node.create_client(Trigger, name)
    deadline = time.monotonic() + timeout_s
    while not client.wait_for_service(timeout_sec=0.2):
        if time.monotonic() > deadline:
            return {"success": False, "message": f"{name} not available"}
    future = client.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    result = future.result()
    return {"success": bool(result.success), "message": result.message} if result else {"success": False}


def main() -> int:
    seconds = float(sys.argv[1])
    rclpy.init()
    node = Node("plain_controller")
    pub = node.create_publisher(JointState, "/fish/reel/command", qos_profile_sensor_data)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    matched = pub.get_subscription_count()
    t0 = time.monotonic()
    sent = 0
    while sent < RATE * seconds:
        due = t0 + sent / RATE
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        msg = JointState(name=["motor"], position=[(OMEGA * sent / RATE) % (2 * math.pi)], velocity=[OMEGA])
        msg.header.stamp = node.get_clock().now().to_msg()
        pub.publish(msg)
        sent += 1
    tune = call(node, "/fish/stiffness_tuner/tune")
    apply = call(node, "/fish/stiffness_tuner/apply")
    print(json.dumps({"matched": matched, "sent": sent, "tune": tune, "apply": apply,
                      "rclpy": rclpy.__file__}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
