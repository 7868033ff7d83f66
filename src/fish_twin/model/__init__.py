"""The offline physics of MODEL.md: pure Python + numpy/scipy, no ROS.

Parameters (:mod:`~fish_twin.model.params`), kinematics M1–M3, tail dynamics M4–M8
(:mod:`~fish_twin.model.tail`), transmission M9–M12, the periodic steady state and runs from
rest, stiffness bounds and optima M13–M19 (:mod:`~fish_twin.model.stiffness`), and design
analysis M20 (:mod:`~fish_twin.model.analysis`).
"""
