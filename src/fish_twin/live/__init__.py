"""The per-message layer: what a node needs between two messages, ROS-free and typed.

Command tracking (:mod:`~fish_twin.live.command`), the tail integrator
(:mod:`~fish_twin.live.tail_integrator`), motor torque and power from the tail
(:mod:`~fish_twin.live.motor_from_tail`), power windows (:mod:`~fish_twin.live.power_window`) and
measured power (:mod:`~fish_twin.live.measured`). Tests drive it with plain Python streams.
"""
