"""rosbag2 bags of the twin: a bounded-loss writer, recovery, offline generation and analysis.

Pure Python on ``rosbags`` (and ``mcap`` for recovery): no ROS installation needed to write,
recover or analyse a bag. The recorder node (:mod:`fish_twin.nodes.bag_recorder`) feeds
:class:`~fish_twin.bag.writer.BagWriter` with the raw CDR bytes it receives.
"""

from fish_twin.bag.errors import BagError

__all__ = ["BagError"]
