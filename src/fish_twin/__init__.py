"""fish_twin: a ROS 2 digital twin of a wire-driven elastic robotic fish.

Layers (imports run downwards only): :mod:`fish_twin.cli`, :mod:`fish_twin.runtime`,
:mod:`fish_twin.nodes` and :mod:`fish_twin.bag` → :mod:`fish_twin.live` → :mod:`fish_twin.model`
(with :mod:`fish_twin.calibration` beside it, offline). :mod:`fish_twin.interfaces` is the one
table of topics; :mod:`fish_twin.paths` the one place for the repository's files.
"""
