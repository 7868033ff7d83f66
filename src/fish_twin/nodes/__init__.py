"""rclpy nodes of the twin: thin adapters between messages and :mod:`fish_twin.model`."""
