"""NXP V7's live magnetic calibration: its magnetic buffer and the 4/7/10-element solvers, one time slice per fusion step."""

from __future__ import annotations


def run_live(mag_counts, mag_ut, loop_hz):
    raise NotImplementedError
