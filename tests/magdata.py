"""Magnetometer test inputs from the studio's simulator: studio CSVs of a tumbling board, and sphere points.

The simulator (studio.simulator) is seeded and deterministic and states its truth: the field B, the dip
angle and the board's hard/soft iron (`SensorModelParams`), which the tests use as independent oracles.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from studio.simulator.board import BoardParams, SimBoard
from studio.simulator.sensors import SensorModelParams

HEADER = "t_s,accel_x_g,accel_y_g,accel_z_g,mag_x_ut,mag_y_ut,mag_z_ut\n"


def sim_readings(profile: str = "tumble", seconds: float = 60.0, seed: int = 1, **sensor_changes):
    """(t_s, accel_g N×3, mag_ut N×3) of the simulated board at 100 Hz; `sensor_changes` edit its sensors."""
    sensors = replace(SensorModelParams(), **sensor_changes) if sensor_changes else SensorModelParams()
    board = SimBoard(BoardParams(profile=profile, seed=seed, sensors=sensors))
    rs = board.readings(int(seconds * 100))
    t = np.array([r.t_s for r in rs])
    return t, np.array([r.accel_g for r in rs], dtype=float), np.array([r.mag_ut for r in rs], dtype=float)


def write_csv(path: Path, t, accel, mag) -> Path:
    """A studio CSV; NaN cells are written empty (no reading), as DESIGN.md's format says."""
    def cell(v):
        return "" if not math.isfinite(v) else repr(float(v))

    with open(path, "w", encoding="utf-8") as f:
        f.write(HEADER)
        for i in range(len(mag)):
            a = accel[i] if accel is not None else (math.nan,) * 3
            f.write(",".join([repr(float(t[i]))] + [cell(v) for v in a] + [cell(v) for v in mag[i]]) + "\n")
    return path


def write_sim_csv(path: Path, profile: str = "tumble", seconds: float = 60.0, seed: int = 1, **sensor_changes) -> Path:
    return write_csv(path, *sim_readings(profile, seconds, seed, **sensor_changes))


def fibonacci_sphere(n: int) -> np.ndarray:
    """n unit vectors spread evenly over the sphere (z = cos of the polar angle is uniform in −1..1)."""
    i = np.arange(n) + 0.5
    polar = np.arccos(1.0 - 2.0 * i / n)
    azimuth = math.pi * (1.0 + 5.0 ** 0.5) * i
    return np.column_stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)])
