"""Sensor Fusion Studio backend: transports, devices, calibration, fusion, the pipeline and the CLI."""

__version__ = "0.1.0"
