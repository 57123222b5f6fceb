"""The camera's near plane: just past viser's background plane while nothing the studio draws is that close.

viser's page draws a plane that fills the view 1 m in front of the camera in every frame, for a background
image; with none set, each of its fragments is discarded, but in software WebGL (SwiftShader) running the
shader over every pixel still cost 4-5 ms of a ~22 ms frame (docs/figures.md, "One tab's sample to pixel").
With the near plane at `CLIPPED_NEAR_M` the plane is clipped before it is rasterised. Anything of the scene
nearer than that would be clipped too, so the near plane goes back to viser's default whenever the camera
comes within `CLEARANCE_M` of any place where the studio draws something (`Ball`s and `Box`es round it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

BACKGROUND_PLANE_M = 1.0
"""How far in front of the camera viser's client draws its background plane (App.tsx, BackgroundImage)."""
CLIPPED_NEAR_M = 1.05
"""The near plane while nothing is close, m: past the background plane."""
VISER_NEAR_M = 0.01
"""viser's own near plane, m (its CameraHandle's default), used while the camera is close to something."""
CLEARANCE_M = 1.3
"""How far the camera must be from everything drawn for the far near plane, m: CLIPPED_NEAR_M and a margin for
the camera moving on before the page is told (a camera message, then the near plane's message back)."""


@dataclass(frozen=True, slots=True)
class Ball:
    """A sphere that holds something drawn (a board, its labels, the magnetometer sphere's points)."""

    centre_m: tuple[float, float, float]
    radius_m: float


@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned box that holds something drawn (the grid and its compass letters)."""

    low_m: tuple[float, float, float]
    high_m: tuple[float, float, float]


def distance_m(point_m: Sequence[float], volume: Ball | Box) -> float:
    """How far `point_m` is from the volume (0 inside it)."""
    if isinstance(volume, Ball):
        return max(0.0, math.dist(point_m, volume.centre_m) - volume.radius_m)
    gaps = (max(lo - p, 0.0, p - hi) for p, lo, hi in zip(point_m, volume.low_m, volume.high_m))
    return math.sqrt(sum(g * g for g in gaps))


def near_plane_m(camera_m: Sequence[float], volumes: Sequence[Ball | Box]) -> float:
    """The near plane for a camera at `camera_m`: past the background plane unless something drawn is close."""
    if all(distance_m(camera_m, v) >= CLEARANCE_M for v in volumes):
        return CLIPPED_NEAR_M
    return VISER_NEAR_M
