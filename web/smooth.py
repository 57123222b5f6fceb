"""The displayed pose between samples: interpolated at the display rate, never more than one sample period behind.

A board that sends 25 or 40 poses a second would move in visible steps on a 60 Hz display. Between
two consecutive samples k−1 and k the display shows slerp(q[k−1], q[k], f), where f is the time since
sample k reached this computer over the period between the two samples, held at 1 until the next
sample comes. The pose shown is then that of a board time between t[k−1] and t[k]: behind the newest
data by (1 − f) periods, at most one. When several samples came since the last display refresh (the
board is faster than the display), the newest is shown as it is: nothing is gained by drawing older ones.
"""

from __future__ import annotations

from dataclasses import dataclass

from studio.rotations import slerp
from studio.samples import Quat

MAX_INTERPOLATED_PERIOD_S = 0.25
"""Longest sample period that is interpolated, s (default 0.25, 4 Hz): across a longer gap (a pause, a
lost link) the pose jumps to the new sample rather than sweeping slowly through an orientation the board
never had."""


@dataclass(frozen=True, slots=True)
class _Sample:
    count: int
    """The pipeline's samples_total when this pose was seen."""
    t_s: float | None
    """Board time of the sample, s."""
    arrived_s: float
    """When it reached this computer (or was first seen), time.monotonic() s."""
    quat: Quat


class PoseSmoother:
    """Turns the newest pose of each display refresh into the pose to draw now (one per displayed board)."""

    def __init__(self, max_period_s: float = MAX_INTERPOLATED_PERIOD_S) -> None:
        self.max_period_s = max_period_s
        self._previous: _Sample | None = None
        self._latest: _Sample | None = None
        self.lag_periods = 0.0
        """How far the last pose drawn was behind the newest sample, in sample periods (0–1)."""

    def pose(self, quat: Quat, samples_total: int, t_s: float | None, arrived_s: float | None,
             now_s: float) -> Quat:
        """The pose to draw at `now_s` (time.monotonic()), given the newest sample's pose and its count."""
        latest = self._latest
        if latest is None or samples_total != latest.count:
            self._previous = latest
            latest = self._latest = _Sample(samples_total, t_s, now_s if arrived_s is None else arrived_s, quat)
        previous = self._previous
        period_s = self._period_s(previous, latest)
        if period_s is None:
            self.lag_periods = 0.0
            return latest.quat
        fraction = min(1.0, max(0.0, (now_s - latest.arrived_s) / period_s))
        self.lag_periods = 1.0 - fraction
        return slerp(previous.quat, latest.quat, fraction)

    def _period_s(self, previous: _Sample | None, latest: _Sample) -> float | None:
        """The period to sweep over, or None when the newest pose is to be drawn as it is."""
        if previous is None or latest.count - previous.count != 1:
            return None  # the first pose, or several samples since the last refresh: draw the newest
        if previous.t_s is None or latest.t_s is None:
            return None
        period_s = latest.t_s - previous.t_s
        if not (0.0 < period_s <= self.max_period_s):
            return None  # a clock step, a repeat, or a gap too long to sweep across
        return period_s
