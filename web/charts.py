"""Rolling uPlot charts of the pipeline's chart window (yaw/pitch/roll first)."""

from __future__ import annotations

import numpy as np
import viser
import viser.uplot

from studio.pipeline import CHART_COLUMNS

MAX_POINTS = 500
"""Points per series sent to the browser; the window is thinned to this (uPlot data is float64)."""

_COL = {name: i for i, name in enumerate(CHART_COLUMNS)}


def thin(rows: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Every k-th row so that at most `max_points` remain (the newest row always kept)."""
    if len(rows) <= max_points:
        return rows
    step = int(np.ceil(len(rows) / max_points))
    return rows[len(rows) - 1 - np.arange(0, len(rows), step)[::-1]]


class AnglesChart:
    """Yaw, pitch and roll in degrees against board time."""

    def __init__(self, server: viser.ViserServer) -> None:
        empty = (np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
        self.handle = server.gui.add_uplot(
            data=empty,
            series=(
                viser.uplot.Series(label="t [s]"),
                viser.uplot.Series(label="yaw", stroke="#e03131", width=1.5),
                viser.uplot.Series(label="pitch", stroke="#2f9e44", width=1.5),
                viser.uplot.Series(label="roll", stroke="#1971c2", width=1.5),
            ),
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(range=(-180.0, 360.0))},
            legend=viser.uplot.Legend(show=True),
            aspect=1.6,
            title="Yaw / pitch / roll [deg]",
        )
        self.points = 0

    def update(self, chart: np.ndarray) -> None:
        rows = chart[~np.isnan(chart[:, _COL["yaw_deg"]])] if len(chart) else chart
        if len(rows) < 2:
            return
        rows = thin(rows)
        self.points = len(rows)
        self.handle.data = (
            rows[:, _COL["t_s"]],
            rows[:, _COL["yaw_deg"]],
            rows[:, _COL["pitch_deg"]],
            rows[:, _COL["roll_deg"]],
        )
