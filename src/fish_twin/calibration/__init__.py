"""Calibration of the model against published targets and recorded bags.

:mod:`~fish_twin.calibration.targets` evaluates a targets file, :mod:`~fish_twin.calibration.observations`
turns recorded series into harmonic observations, and :mod:`~fish_twin.calibration.fit` fits the
free parameters by bounded least squares. Offline, on top of :mod:`fish_twin.model`.
"""
