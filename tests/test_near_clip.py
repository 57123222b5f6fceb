"""web.near_clip: distances to what is drawn, and the near plane each camera gets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from web.tab_view import DEMO_CAMERA_M, STUDIO_CAMERA_M
from web.compare import GHOST_PALETTE, ghost_slot, label_position_m
from web.magsphere import ORIGIN
from web.near_clip import (BACKGROUND_PLANE_M, CLEARANCE_M, CLIPPED_NEAR_M, VISER_NEAR_M, Ball, Box, distance_m,
                            near_plane_m)
from web.pose import PoseView


def test_distances_match_a_dense_sampling_of_each_volume():
    rng = np.random.default_rng(3)
    ball, box = Ball((1.0, -2.0, 0.5), 0.7), Box((-1.0, -0.5, -0.55), (2.0, 1.5, -0.45))
    # the volumes' own points, sampled densely: the nearest of them is the distance (within the sampling step)
    u = rng.normal(size=(20000, 3))
    ball_pts = np.array(ball.centre_m) + u / np.linalg.norm(u, axis=1)[:, None] * ball.radius_m
    box_pts = rng.uniform(box.low_m, box.high_m, size=(200000, 3))
    for point in [(0.0, 0.0, 3.0), (5.0, -4.0, -1.0), (1.2, -2.1, 0.4), (0.5, 0.5, 0.0), (-3.0, 4.0, -0.5)]:
        inside_ball = math.dist(point, ball.centre_m) <= ball.radius_m
        expected = 0.0 if inside_ball else float(np.min(np.linalg.norm(ball_pts - point, axis=1)))
        assert distance_m(point, ball) == pytest.approx(expected, abs=0.02)
        assert distance_m(point, box) == pytest.approx(float(np.min(np.linalg.norm(box_pts - point, axis=1))),
                                                       abs=0.06)


def test_the_studio_camera_clips_the_background_plane_and_a_close_camera_does_not():
    assert CLIPPED_NEAR_M > BACKGROUND_PLANE_M and CLEARANCE_M > CLIPPED_NEAR_M
    volumes = PoseView.volumes() + [Ball(ORIGIN, 0.8)]
    assert near_plane_m(STUDIO_CAMERA_M, volumes) == CLIPPED_NEAR_M
    assert near_plane_m(DEMO_CAMERA_M, volumes) == VISER_NEAR_M  # 1.7 m from the board: its labels are closer
    assert near_plane_m((0.0, -1.5, 0.5), volumes) == VISER_NEAR_M  # zoomed in on the board
    assert near_plane_m((0.0, 0.0, 0.5), volumes) == VISER_NEAR_M  # inside it
    assert near_plane_m((3.0, 0.0, -0.5), volumes) == VISER_NEAR_M  # just off the grid's east edge, by the "E"
    assert near_plane_m((0.0, 0.0, 5.0), volumes) == CLIPPED_NEAR_M  # high above everything
    assert near_plane_m((0.0, 0.0, 5.0), volumes + [Ball((0.0, 0.0, 4.5), 0.47)]) == VISER_NEAR_M  # a board there


def test_every_ghost_label_the_page_can_show_lies_inside_the_board_zone():
    # NXP's algorithms (Q3 … Q9) take the palette's last slots, the highest of the labels' helix
    zone = PoseView.volumes()[1]
    for name in GHOST_PALETTE:
        label_m = label_position_m(ghost_slot(name))
        assert distance_m(label_m, zone) == 0.0, name
        assert math.dist(label_m, zone.centre_m) <= zone.radius_m - 0.05, name  # room for the text
