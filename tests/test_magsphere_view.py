"""web.magsphere's view: how many raw points it draws, and how far out they reach."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from studio.calibration.quality import REGION_CENTRES
from web.magsphere import GUIDE_REACH, MAX_RAW_POINTS, ORIGIN, RADIUS, MagSphereView


class _Scene:
    """Takes what the view adds; each handle keeps what is set on it."""

    def __getattr__(self, _name):
        return lambda *_a, **_k: SimpleNamespace()


def _snap(raw: np.ndarray, running: bool = False, points: np.ndarray | None = None):
    progress = SimpleNamespace(suggested_direction=None, region_filled=[False] * len(REGION_CENTRES))
    return SimpleNamespace(calibration=SimpleNamespace(magnetic=None, running=running, progress=progress),
                           mag_raw_ut=raw, mag_points_ut=np.zeros((0, 3)) if points is None else points)


def _ring(n: int, radius_ut: float = 50.0) -> np.ndarray:
    a = np.linspace(0.0, 20.0 * np.pi, n)
    return np.stack([radius_ut * np.cos(a), radius_ut * np.sin(a), 5.0 * np.sin(a / 7.0)], axis=1)


def test_the_recent_stream_is_thinned_evenly_to_the_cap_and_the_calibrators_points_are_all_drawn():
    sphere = MagSphereView(SimpleNamespace(scene=_Scene()))
    raw = _ring(2000)  # the pipeline keeps 2000 (PipelineParams.mag_points)
    sphere.update(_snap(raw))
    assert sphere.raw_count == 1000 <= MAX_RAW_POINTS  # every second reading
    drawn = np.asarray(sphere.raw.points)
    gaps = np.linalg.norm(np.diff(drawn, axis=0), axis=1)
    assert gaps.max() < 1.5 * np.median(gaps)  # evenly: no stretch left out
    for n in (1, 999, 1500):
        sphere.update(_snap(_ring(n)))
        assert sphere.raw_count == n
    sphere.update(_snap(raw, running=True, points=_ring(800)))  # calibrating: what the calibrator holds, all of it
    assert sphere.raw_count == 800


def test_the_sphere_reaches_as_far_as_its_raw_points():
    sphere = MagSphereView(SimpleNamespace(scene=_Scene()))
    assert sphere.volume().radius_m == GUIDE_REACH > RADIUS
    raw = np.zeros((300, 3))
    raw[:, 0] = np.linspace(0.0, 300.0, 300)  # a trail, far from round: drawn well beyond the sphere's radius
    sphere.update(_snap(raw))
    drawn = np.asarray(sphere.raw.points)
    assert sphere.volume().centre_m == ORIGIN
    assert sphere.volume().radius_m == pytest.approx(float(np.max(np.linalg.norm(drawn, axis=1))))
    assert sphere.volume().radius_m > 1.5 * RADIUS
