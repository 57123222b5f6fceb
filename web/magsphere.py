"""The magnetic calibration sphere: raw and calibrated points, the fitted ellipsoid, coverage and guidance.

Scene nodes (DESIGN.md): `/mag/raw` (recent raw readings from the first samples on; while a
calibration runs, the raw points it has collected),
`/mag/calibrated` (the calibrator's points after calibration), `/mag/fit` (the fitted ellipsoid
wireframe), plus `/mag/coverage` (the 100 MotionCal regions, red while empty) and `/mag/next`
(an arrow to the region to fill next). Everything is drawn centred on the hard iron and scaled
so the earth-field sphere has radius `RADIUS`, beside the board.
"""

from __future__ import annotations

import numpy as np
import viser

from studio.rotations import quat_from_matrix
from studio.calibration.magnetic import MagCalibration
from studio.calibration.quality import REGION_CENTRES
from studio.pipeline import StudioSnapshot
from web.near_clip import Ball

RADIUS = 0.55
"""Drawn radius of the calibrated sphere, scene units."""
ORIGIN = (-1.5, 0.3, 0.15)
"""Where the sphere sits in the scene: beside the board."""
MAX_RAW_POINTS = 1500
"""Most raw points drawn: the recent stream (2,000 readings) is thinned evenly to at most this, every second one,
plenty to show its shape (MotionCal shows 650); in software WebGL each point drawn costs ~3 us of every frame
(docs/figures.md). The calibrator's points (at most 800) are all drawn."""
FILLED, EMPTY = np.array([40, 180, 80], dtype=np.uint8), np.array([230, 50, 50], dtype=np.uint8)
RAW_COLOUR = (140, 140, 150)
"""Raw readings are grey, calibrated ones blue, filled regions green, empty regions red: four distinct colours."""
CALIBRATED_COLOUR = (40, 110, 230)
NEXT_COLOUR = (250, 170, 20)
GUIDE_REACH = RADIUS * 1.35 + 0.05
"""How far from ORIGIN the coverage, the arrow to the next region and the title reach, scene units."""


def legend_html() -> str:
    """The sphere's colour key, for the Mag cal tab."""
    def dot(rgb, text):
        return (f"<span style='display:inline-block;width:9px;height:9px;border-radius:50%;"
                f"background:rgb{tuple(int(c) for c in rgb)};margin:0 3px 0 8px'></span>{text}")
    return ("<div style='font-size:11px'>" + dot(RAW_COLOUR, "raw") + dot(CALIBRATED_COLOUR, "calibrated")
            + dot(FILLED, "region filled") + dot(EMPTY, "region empty") + dot(NEXT_COLOUR, "turn here next")
            + "</div>")


def ellipsoid_pose(cal: MagCalibration) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """(semi-axes in µT, orientation) of the raw-data ellipsoid |invW·(x − V)| = B."""
    inv_w = np.array(cal.soft_iron_inv, dtype=float)
    sym = 0.5 * (inv_w + inv_w.T)
    eigvals, eigvecs = np.linalg.eigh(sym)
    if np.linalg.det(eigvecs) < 0:
        eigvecs[:, 0] = -eigvecs[:, 0]
    eigvals = np.clip(eigvals, 1e-6, None)
    axes = tuple(float(cal.field_ut / v) for v in eigvals)
    return axes, quat_from_matrix(eigvecs)  # type: ignore[return-value]


class MagSphereView:
    """Shared by every tab (the point clouds are the heavy part); refreshed at a few Hz."""

    def __init__(self, server: viser.ViserServer) -> None:
        scene = server.scene
        self.root = scene.add_frame("/mag", show_axes=False, position=ORIGIN)
        self.raw = scene.add_point_cloud("/mag/raw", points=np.zeros((1, 3), np.float32), colors=RAW_COLOUR,
                                         point_size=0.012, point_shape="circle", precision="float32")
        self.calibrated = scene.add_point_cloud("/mag/calibrated", points=np.zeros((1, 3), np.float32),
                                                colors=CALIBRATED_COLOUR, point_size=0.014, point_shape="circle",
                                                precision="float32", visible=False)
        self.fit = None
        self.coverage = scene.add_point_cloud("/mag/coverage", points=np.array(REGION_CENTRES, np.float32) * RADIUS * 1.12,
                                              colors=np.tile(EMPTY, (100, 1)), point_size=0.03,
                                              point_shape="rounded", precision="float32", visible=False)
        self.next_arrow = scene.add_arrows("/mag/next", points=np.zeros((1, 2, 3), np.float32),
                                           colors=NEXT_COLOUR, shaft_radius=0.012, head_radius=0.035,
                                           head_length=0.08, visible=False)
        self.label = scene.add_label("/mag/title", text="magnetometer", position=(0.0, 0.0, RADIUS + 0.2),
                                     anchor="center-center")
        self._server = server
        self._fit_key = None
        self.raw_count = 0
        self.calibrated_count = 0
        self.reach = GUIDE_REACH
        """How far from ORIGIN something of the sphere is drawn now, scene units (raw points can stand far out)."""

    def _centre_and_scale(self, snap: StudioSnapshot) -> tuple[np.ndarray, float]:
        cal = snap.calibration.magnetic
        raw = snap.mag_raw_ut
        if cal is not None and cal.is_calibrated:
            return np.array(cal.hard_iron_ut), RADIUS / max(cal.field_ut, 1e-6)
        if len(raw):
            centre = raw.mean(axis=0)
            radius = float(np.median(np.linalg.norm(raw - centre, axis=1))) if len(raw) > 10 else 50.0
            return centre, RADIUS / max(radius, 1e-6)
        return np.zeros(3), RADIUS / 50.0

    def update(self, snap: StudioSnapshot) -> None:
        centre, k = self._centre_and_scale(snap)
        # While calibrating, the raw cloud is what the calibrator collected (it grows as the board is
        # tumbled); before, it is the recent raw stream.
        collecting = snap.calibration.running and len(snap.mag_points_ut) > 0
        raw = snap.mag_points_ut if collecting else snap.mag_raw_ut
        if len(raw):
            step = -(-len(raw) // MAX_RAW_POINTS)  # ceiling: never more than MAX_RAW_POINTS
            drawn = ((raw[::step] - centre) * k).astype(np.float32)
            self.raw.points = drawn
            self.raw_count = len(drawn)
            self.reach = max(GUIDE_REACH, float(np.max(np.linalg.norm(drawn, axis=1))))
        cal = snap.calibration.magnetic
        points = snap.mag_points_ut
        if cal is not None and cal.is_calibrated and len(points):
            self.calibrated.points = (cal.apply_array(points) * k).astype(np.float32)
            self.calibrated.visible = True
            self.calibrated_count = len(points)
            self._update_fit(cal, centre, k)
        elif self.fit is not None and cal is None:
            self.fit.remove()
            self.fit = None
            self._fit_key = None
            self.calibrated.visible = False
        progress = snap.calibration.progress
        show_guidance = snap.calibration.running
        self.coverage.visible = show_guidance
        self.next_arrow.visible = show_guidance and progress.suggested_direction is not None
        if show_guidance:
            filled = np.array(progress.region_filled)
            self.coverage.colors = np.where(filled[:, None], FILLED, EMPTY).astype(np.uint8)
            if progress.suggested_direction is not None:
                tip = np.array(progress.suggested_direction) * RADIUS * 1.35
                self.next_arrow.points = np.array([[tip * 0.55, tip]], dtype=np.float32)

    def volume(self) -> Ball:
        """Where the sphere is drawn (web.near_clip)."""
        return Ball(ORIGIN, self.reach)

    def _update_fit(self, cal: MagCalibration, centre: np.ndarray, k: float) -> None:
        key = (cal.hard_iron_ut, cal.soft_iron_inv, cal.field_ut, tuple(centre), k)
        if key == self._fit_key:
            return
        axes, q = ellipsoid_pose(cal)
        position = tuple(float(c) for c in (np.array(cal.hard_iron_ut) - centre) * k)
        scale = tuple(a * k for a in axes)
        if self.fit is None:
            self.fit = self._server.scene.add_icosphere("/mag/fit", radius=1.0, color=(120, 120, 255), subdivisions=2,
                                                        wireframe=True, opacity=0.5, scale=scale, wxyz=q,
                                                        position=position)
        else:
            self.fit.scale = scale
            self.fit.wxyz = np.array(q)
            self.fit.position = position
        self._fit_key = key
