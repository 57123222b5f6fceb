"""Several boards at once: their poses side by side or overlaid (after mounting alignment), differences, figures.

The first pipeline is the primary board (`/board`); each further one is `/boards/<i>`. The mounting
rotation between board i and the primary is estimated from their gyro and accelerometer streams
(`studio.compare.estimate_mounting`); overlaid, board i is drawn aligned (q_i ⊗ q_R⁻¹), so two
healthy boards coincide. The difference of their yaw/pitch/roll over time is tracked here, once for
every tab.
"""

from __future__ import annotations

import html
from collections import deque

import numpy as np
import viser.uplot

from studio.rotations import quat_mul, quat_normalise
from studio.compare import MountingEstimate, MountingParams, aligned, estimate_mounting
from studio.fusion.frames import angles_from_quat, frame_quat_from_enu
from studio.pipeline import CHART_INDEX as _COL
from studio.pipeline import Pipeline, PoseSnapshot, StudioSnapshot
from web.charts import _series
from web.models import MeshPart, board_parts
from web.pose import GHOST_COLOURS, add_parts, board_to_enu

SIDE_BY_SIDE_STEP = (0.0, -1.0, 0.0)
"""Where board i stands relative to the previous one when side by side, scene units."""


def estimate_from_snapshots(a: StudioSnapshot, b: StudioSnapshot) -> MountingEstimate:
    """The mounting of board b relative to board a, from their chart windows (calibrated gyro and accel)."""
    def cols(snap: StudioSnapshot, names):
        return snap.chart[:, [_COL[n] for n in names]] if len(snap.chart) else np.zeros((0, len(names)))

    gyro, accel = ("gyro_x_dps", "gyro_y_dps", "gyro_z_dps"), ("accel_x_g", "accel_y_g", "accel_z_g")
    rate = max(a.rate_hz, b.rate_hz, 1.0)
    params = MountingParams(max_pair_gap_s=0.5 / rate)
    return estimate_mounting(cols(a, ["host_t_s"])[:, 0], cols(a, gyro), cols(a, accel),
                             cols(b, ["host_t_s"])[:, 0], cols(b, gyro), cols(b, accel), params)


def difference_deg(a_deg, b_deg):
    """b − a the short way round, in (−180, 180]: boards either side of a wrap (359° and 1°) differ by 2°, not a turn."""
    d = (np.asarray(b_deg, dtype=float) - np.asarray(a_deg, dtype=float)) % 360.0
    return np.where(d > 180.0, d - 360.0, d)


class Differences:
    """Yaw/pitch/roll of board i (aligned) minus the primary's, sampled at each refresh, in the primary's frame."""

    def __init__(self, history: int = 600) -> None:
        self.t: deque = deque(maxlen=history)
        self.d: deque = deque(maxlen=history)

    def add(self, host_t_s: float, frame: str, q_a_enu, q_b_enu) -> None:
        ra, pa, ya, _ = angles_from_quat(frame, frame_quat_from_enu(frame, q_a_enu))
        rb, pb, yb, _ = angles_from_quat(frame, frame_quat_from_enu(frame, q_b_enu))
        self.t.append(host_t_s)
        self.d.append(tuple(float(x) for x in difference_deg((ya, pa, ra), (yb, pb, rb))))

    def arrays(self):
        if len(self.t) < 2:
            return None
        d = np.array(self.d)
        return np.array(self.t) - self.t[0], d[:, 0], d[:, 1], d[:, 2]


class BoardsModel:
    """Shared state of the extra boards: their pipelines, mounting estimates and difference trackers."""

    def __init__(self, primary: Pipeline) -> None:
        self.primary = primary
        self.extra: list[Pipeline] = []
        self.mounts: dict[int, MountingEstimate] = {}
        self.diffs: dict[int, Differences] = {}
        self.overlaid = False

    def add(self, pipeline: Pipeline) -> int:
        self.extra.append(pipeline)
        index = len(self.extra)
        self.diffs[index] = Differences()
        return index

    def align(self) -> list[str]:
        """Estimates every extra board's mounting now; returns one line per board for the user."""
        primary = self.primary.snapshot()
        lines = []
        for i, pipe in enumerate(self.extra, 1):
            est = estimate_from_snapshots(primary, pipe.snapshot())
            if est.ok:
                self.mounts[i] = est
                lines.append(f"board {i + 1}: mounted {est.angle_deg:.1f}° from board 1 "
                             f"(residual {est.residual_deg:.2f}°, {est.pairs_used} pairs)")
            else:
                lines.append(f"board {i + 1}: " + "; ".join(est.reasons))
        return lines

    def update(self, primary: StudioSnapshot | PoseSnapshot, snaps: list[StudioSnapshot] | list[PoseSnapshot]) -> None:
        oa = primary.orientations.get(primary.algorithm)
        for i, snap in enumerate(snaps, 1):
            ob = snap.orientations.get(snap.algorithm)
            if oa is None or ob is None:
                continue
            q_b = board_to_enu(ob)
            if i in self.mounts:
                q_b = aligned(q_b, self.mounts[i])
            self.diffs[i].add(primary.host_t_s, primary.frame, board_to_enu(oa), q_b)


def figures_table(snaps: list[StudioSnapshot], model: BoardsModel) -> str:
    """One row per board: device, rate, algorithm, calibration figures and mounting."""
    rows = []
    for i, s in enumerate(snaps):
        p, cal = s.calibration.progress, s.calibration.magnetic
        fit = f"{p.fit_error_pct:.1f}" if p.fit_error_pct is not None else "–"
        field = f"{cal.field_ut:.1f}" if cal is not None else "–"
        mount = model.mounts.get(i)
        mnt = f"{mount.angle_deg:.1f}°" if mount is not None else ("ref" if i == 0 else "–")
        rows.append(f"<tr><td>{i + 1}</td><td>{html.escape(s.device_url or '')}</td><td>{s.rate_hz:.0f}</td>"
                    f"<td>{s.algorithm}</td><td>{p.model or '–'}</td><td>{fit}</td><td>{p.gaps_pct:.0f}</td>"
                    f"<td>{field}</td><td>{mnt}</td></tr>")
    head = "<tr><th>#</th><th>device</th><th>Hz</th><th>alg</th><th>model</th><th>fit %</th><th>gaps %</th>" \
           "<th>B µT</th><th>mount</th></tr>"
    return f"<table style='font-size:11px;width:100%'>{head}{''.join(rows)}</table>"


class BoardsTab:
    """One browser tab's view of the extra boards: poses, the comparison chart and the figures table."""

    def __init__(self, client, model: BoardsModel, notify) -> None:
        self.client = client
        self.model = model
        self.frames: dict[int, object] = {}
        gui = client.gui
        with gui.add_folder("Boards", expand_by_default=True):
            self.mode = gui.add_dropdown("Layout", options=("Side by side", "Overlaid"), initial_value="Side by side")
            align = gui.add_button("Align mounting")
            self.table = gui.add_html("")
            self.chart = gui.add_uplot(
                data=(np.zeros(2),) * 4, series=_series(("Δyaw", "Δpitch", "Δroll"), ("#e03131", "#2f9e44", "#1971c2")),
                scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
                legend=viser.uplot.Legend(show=True), aspect=2.0, title="Board 2 − board 1 [deg]")

        @align.on_click
        def _(_e) -> None:
            for line in model.align():
                notify("Mounting alignment", line)

        self.mode.on_update(lambda _e: setattr(model, "overlaid", self.mode.value == "Overlaid"))

    def _frame(self, index: int):
        if index not in self.frames:
            colour = GHOST_COLOURS[(index - 1) % len(GHOST_COLOURS)]
            frame = self.client.scene.add_frame(f"/boards/{index}", show_axes=False)
            add_parts(self.client.scene, f"/boards/{index}/model",
                      [MeshPart(p.name, p.vertices, p.faces, colour if p.name == "pcb" else p.color)
                       for p in board_parts()])
            self.client.scene.add_label(f"/boards/{index}/label", text=f"board {index + 1}", position=(0, 0.45, 0.05))
            self.frames[index] = frame
        return self.frames[index]

    def refresh_pose(self, snaps: list[StudioSnapshot] | list[PoseSnapshot], heading_offset) -> None:
        for i, snap in enumerate(snaps, 1):
            o = snap.orientations.get(snap.algorithm)
            frame = self._frame(i)
            if self.model.overlaid:
                frame.position = (0.0, 0.0, 0.0)
            else:
                frame.position = tuple(c * i for c in SIDE_BY_SIDE_STEP)
            if o is not None:
                q = board_to_enu(o)
                if self.model.overlaid and i in self.model.mounts:
                    q = aligned(q, self.model.mounts[i])
                frame.wxyz = np.array(quat_normalise(quat_mul(heading_offset, q)))

    def refresh_panel(self, primary: StudioSnapshot, snaps: list[StudioSnapshot]) -> None:
        self.table.content = figures_table([primary, *snaps], self.model)
        arrays = self.model.diffs.get(1).arrays() if 1 in self.model.diffs else None
        if arrays is not None and all(np.isfinite(a).all() for a in arrays):
            self.chart.data = arrays
