"""Telemetry of the nodes with no physics in it: stream rate and loss, latency histograms."""
