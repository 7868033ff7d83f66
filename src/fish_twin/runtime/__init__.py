"""Running the graph: the embedded launcher, the node list, discovery profiles, stop signals, the demo."""
