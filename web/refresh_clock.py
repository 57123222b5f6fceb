"""When the refresh loop's parts are due: each on a fixed grid of its period, so that a late refresh does not delay the rest.

Counted from when each refresh ran, every one of them that ran late (the loop woke 2–5 ms after its time on a
loaded machine: other threads held the interpreter, or the OS scheduled it late) pushed every later one back
by as much: 60 poses a second became 49–54, and ten control tabs got 46 of them. On the grid a late refresh is
followed by the next one at its own time, so the rate stays the period's; after a stall longer than a period the
missed refreshes are skipped, not caught up in a burst (the page would draw poses nobody sees).

A pose refresh that is due waits for the next sample to be fused (at most SAMPLE_WAIT_SHARE of the pose period),
then draws it at once: due at a time of its own, it drew a sample that had waited 0–5 ms at 200 Hz (2.8 ms
median, 6.3 ms p95 of one tab's sample to pixel). The grid stays the grid: the wait only moves each refresh
within its own period.
"""

from __future__ import annotations

import math

SAMPLE_WAIT_SHARE = 0.3
"""Share of the pose period a due pose refresh waits for the next sample at most (5 ms at 60 Hz: one sample
period at 200 Hz; a slower board's refresh goes on without one, interpolated by web.smooth as before)."""


def next_due_s(due_s: float, period_s: float, now_s: float) -> float:
    """The first time on the grid `due_s + k·period_s` (k ≥ 1) after `now_s`: when a refresh due at `due_s`
    that ran at `now_s` is due next."""
    following_s = due_s + period_s
    if following_s > now_s:
        return following_s
    return due_s + (math.floor((now_s - due_s) / period_s) + 1) * period_s


class RefreshClock:
    """The due times of named periodic parts (pose, chart, panel); the refresh loop's alone."""

    def __init__(self, periods_s: dict[str, float], start_s: float) -> None:
        self.periods_s = dict(periods_s)
        self.due_s = {name: start_s for name in periods_s}

    def take_due(self, now_s: float) -> set[str]:
        """The parts due at `now_s`, each moved on to its next time on its grid."""
        parts = {name for name, t in self.due_s.items() if now_s >= t}
        for name in parts:
            self.due_s[name] = next_due_s(self.due_s[name], self.periods_s[name], now_s)
        return parts

    def next_s(self) -> float:
        """When the next part is due."""
        return min(self.due_s.values())
