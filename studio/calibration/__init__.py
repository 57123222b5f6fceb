"""Calibration: magnetic hard/soft iron, accelerometer precision calibration and gyro offset."""
