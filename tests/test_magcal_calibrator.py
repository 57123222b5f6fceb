"""The measurement buffer and the live MagCalibrator state machine, on tumbles generated here with numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.calibration.buffer import BufferParams, MagBuffer
from studio.calibration.magcal import MagCalibrator, MagCalParams, MagCalState, inclination_deg
from studio.calibration.magnetic import MagCalibration


def rotations(n, rate_hz, rng, one_axis=False):
    """N×3×3 body→world rotations: a smooth random tumble, or yaw-only turning with ±2° tilt."""
    t = np.arange(n) / rate_hz
    if one_axis:
        yaw = np.radians(720.0) * t / t[-1]
        tilt = np.radians(2.0) * np.sin(2 * np.pi * 0.2 * t)
        cy, sy, ct, st = np.cos(yaw), np.sin(yaw), np.cos(tilt), np.sin(tilt)
        rz = np.stack([np.stack([cy, -sy, 0 * cy], -1), np.stack([sy, cy, 0 * cy], -1),
                       np.stack([0 * cy, 0 * cy, 1 + 0 * cy], -1)], -2)
        rx = np.stack([np.stack([1 + 0 * ct, 0 * ct, 0 * ct], -1), np.stack([0 * ct, ct, -st], -1),
                       np.stack([0 * ct, st, ct], -1)], -2)
        return rz @ rx
    w = np.zeros((n, 3))
    for ax in range(3):
        for _ in range(4):
            w[:, ax] += np.sin(2 * np.pi * rng.uniform(0.02, 0.3) * t + rng.uniform(0, 2 * np.pi))
    w *= np.radians(90.0) / math.sqrt(2.0) / rate_hz
    out = np.empty((n, 3, 3))
    r = np.eye(3)
    for i in range(n):
        out[i] = r
        a = np.linalg.norm(w[i])
        k = w[i] / a if a > 0 else np.zeros(3)
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        r = r @ (np.eye(3) + math.sin(a) * kx + (1 - math.cos(a)) * kx @ kx)
    return out


def phone(seconds=60.0, seed=0, one_axis=False, soft=True, noise=1.0, rate_hz=100.0):
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz)
    rot = rotations(n, rate_hz, rng, one_axis)
    b_world = 48.0 * np.array([0.0, math.cos(math.radians(60)), -math.sin(math.radians(60))])
    body = np.einsum("nji,j->ni", rot, b_world)
    accel = np.einsum("nji,j->ni", rot, np.array([0.0, 0.0, 1.0]))
    d = rng.normal(size=3)
    v = d / np.linalg.norm(d) * 1000.0
    w = np.eye(3)
    if soft:
        w = np.diag(rng.uniform(0.85, 1.15, 3))
        off = rng.uniform(-0.08, 0.08, 3)
        w[0, 1] = w[1, 0] = off[0]
        w[0, 2] = w[2, 0] = off[1]
        w[1, 2] = w[2, 1] = off[2]
    raw = body @ w.T + v + rng.normal(0, noise, (n, 3))
    k = np.linalg.det(w) ** (1 / 3)
    return raw, accel, np.arange(n) / rate_hz, dict(V=v, invW=np.linalg.inv(w) * k, B=48.0 * k)


def feed(cal, raw, accel=None, t=None, every=20):
    states = []
    for i in range(len(raw)):
        cal.add(raw[i], None if accel is None else accel[i], None if t is None else float(t[i]))
        if i % every == every - 1:
            states.append(cal.step().state)
    states.append(cal.step(force=True).state)
    return states


# --- buffer --------------------------------------------------------------------------------------------------

def test_buffer_merges_close_readings_and_counts_bad_ones():
    buf = MagBuffer(BufferParams(max_points=50, min_distance_ut=1.5))
    assert buf.add((10.0, 0.0, 0.0))
    assert buf.add((10.5, 0.0, 0.0))  # merged, not a second point
    assert len(buf) == 1 and buf.points()[0, 0] == pytest.approx(10.25)
    assert not buf.add((math.nan, 0.0, 0.0))
    assert not buf.add((1e9, 0.0, 0.0))
    assert not buf.add(None)  # type: ignore[arg-type]
    assert not buf.add(("x", 1, 2))
    s = buf.stats
    assert (s.offered, s.stored, s.merged, s.rejected_nonfinite, s.rejected_range) == (6, 1, 1, 3, 1)


def test_buffer_is_bounded_and_keeps_sparse_directions():
    rng = np.random.default_rng(1)
    buf = MagBuffer(BufferParams(max_points=600))
    lonely = np.array([0.0, 0.0, -45.0])
    buf.add(lonely)
    # thousands of readings crowding the northern hemisphere must not evict the lone southern one
    d = rng.normal(size=(5000, 3))
    d[:, 2] = np.abs(d[:, 2])
    for p in d / np.linalg.norm(d, axis=1, keepdims=True) * 45.0:
        buf.add(p)
    pts = buf.points()
    assert len(pts) == 600
    assert np.any(np.all(np.isclose(pts, lonely), axis=1))
    assert buf.stats.retired > 0
    # the survivors are spread over the hemisphere's 256 bins, not the latest 600 readings
    assert buf.occupied_bins() > 240


def test_buffer_retires_oldest_when_full_and_recentre_keeps_points():
    buf = MagBuffer(BufferParams(max_points=20, min_distance_ut=0.1, bands=2, longitudes=2))
    for i in range(40):
        buf.add((0.0, 0.0, 50.0 + i))  # one bin; a FIFO then
    pts = buf.points()
    assert len(pts) == 20 and pts[:, 2].min() == 70.0
    buf.recentre((0.0, 0.0, 1000.0))
    assert len(buf.points()) == 20
    slots, _, _ = buf.snapshot()
    assert buf.remove(slots[:5]) == 5 and len(buf) == 15


# --- calibrator ----------------------------------------------------------------------------------------------

def test_phone_like_distortion_is_recovered():
    raw, accel, t, truth = phone(seconds=60.0, seed=2)
    cal = MagCalibrator()
    assert cal.state is MagCalState.COLLECTING and cal.calibration is None
    states = feed(cal, raw, accel, t)
    assert states[0] is MagCalState.COLLECTING
    assert MagCalState.FITTING in states or MagCalState.VALID in states
    assert states[-1] is MagCalState.VALID
    c = cal.calibration
    assert c.model == 10
    assert np.linalg.norm(np.array(c.hard_iron_ut) - truth["V"]) < 0.25
    assert abs(c.field_ut - truth["B"]) < 0.25
    assert np.linalg.norm(np.array(c.soft_iron_inv) - truth["invW"]) / np.linalg.norm(truth["invW"]) < 0.005
    assert c.inclination_deg == pytest.approx(60.0, abs=1.0)
    p = cal.progress
    assert p.model == 10 and p.gaps_pct < 5 and p.points <= p.max_points
    assert len(p.region_counts) == 100 and len(p.region_centres) == 100
    assert p.fits_accepted >= 1 and p.last_step_ms >= 0
    assert cal.points().shape == (p.points, 3)


def test_one_axis_rotation_is_not_accepted_as_ten_elements_and_says_why():
    raw, accel, t, _ = phone(seconds=40.0, seed=3, one_axis=True)
    cal = MagCalibrator()
    feed(cal, raw, accel, t)
    assert cal.calibration is None or cal.calibration.model != 10
    assert any("one axis" in r for r in cal.progress.reasons)


def test_sphere_without_soft_iron_keeps_the_simpler_model():
    raw, accel, t, truth = phone(seconds=40.0, seed=4, soft=False)
    cal = MagCalibrator()
    feed(cal, raw, accel, t)
    assert cal.calibration.model == 4
    assert np.linalg.norm(np.array(cal.calibration.hard_iron_ut) - truth["V"]) < 0.3
    assert any("not clearly better" in r for r in cal.progress.reasons)


def test_constant_vector_never_calibrates():
    cal = MagCalibrator()
    feed(cal, np.tile([30.0, -5.0, 20.0], (2000, 1)))
    assert cal.state is MagCalState.COLLECTING and cal.calibration is None
    assert cal.progress.reasons and len(cal.points()) == 1


def test_nan_rows_and_spikes_are_ignored():
    raw, accel, t, truth = phone(seconds=40.0, seed=5)
    rng = np.random.default_rng(0)
    raw[rng.choice(len(raw), 200, replace=False)] = np.nan
    raw[rng.choice(len(raw), 50, replace=False)] = 1e9
    idx = rng.choice(len(raw), 20, replace=False)
    raw[idx] += rng.uniform(200, 400, (20, 3))
    cal = MagCalibrator()
    feed(cal, raw, accel, t)
    c = cal.calibration
    assert c is not None
    values = list(c.hard_iron_ut) + [x for r in c.soft_iron_inv for x in r] + [c.field_ut, c.fit_error_pct]
    assert all(math.isfinite(x) for x in values)
    assert np.linalg.norm(np.array(c.hard_iron_ut) - truth["V"]) < 0.5
    assert cal.progress.buffer.rejected_nonfinite >= 190 and cal.progress.buffer.rejected_range >= 45


def test_rejected_refit_keeps_the_last_good_calibration():
    raw, accel, t, _ = phone(seconds=40.0, seed=6)
    cal = MagCalibrator(MagCalParams(max_point_age_s=20.0))
    feed(cal, raw, accel, t)
    good = cal.calibration
    assert good is not None
    # the environment changes to something no earth field can be: B ≈ 150 µT around another centre
    rng = np.random.default_rng(1)
    d = rng.normal(size=(4000, 3))
    wild = d / np.linalg.norm(d, axis=1, keepdims=True) * 150.0 + 2000.0
    feed(cal, wild, t=t[-1] + np.arange(1, 4001) / 100.0)
    # refits on the remaining good points may still be accepted; the wild field never is
    c = cal.calibration
    assert cal.progress.buffer.expired > 0
    assert cal.state is MagCalState.VALID and abs(c.field_ut - good.field_ut) < 1.0
    assert np.linalg.norm(np.subtract(c.hard_iron_ut, good.hard_iron_ut)) < 1.0
    assert any("outside" in r for r in cal.progress.reasons)


def test_fit_error_ages_with_sample_time():
    raw, accel, t, _ = phone(seconds=30.0, seed=7, soft=False)
    cal = MagCalibrator(MagCalParams(fit_error_aging_s=10.0, refit_min_changes=10**9))
    feed(cal, raw, accel, t)
    before = cal.progress.aged_fit_error_pct
    for i in range(1, 1001):  # 10 s more of the same reading: nothing new to fit
        cal.add(raw[-1], None, float(t[-1] + i / 100.0))
    after = cal.step().aged_fit_error_pct
    assert after == pytest.approx(before * math.e, rel=0.01)


def test_forced_model_and_loaded_calibration():
    raw, accel, t, _ = phone(seconds=30.0, seed=8)
    cal = MagCalibrator(MagCalParams(models=(7,)))
    feed(cal, raw, accel, t)
    assert cal.calibration.model == 7
    loaded = MagCalibration(10, (1.0, 2.0, 3.0), ((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)), 45.0, 3.0)
    cal2 = MagCalibrator(initial=loaded)
    assert cal2.state is MagCalState.VALID and cal2.calibration is loaded
    cal2.reset()
    assert cal2.calibration is loaded and len(cal2.points()) == 0


def test_progress_guides_toward_missing_directions():
    raw, accel, t, _ = phone(seconds=30.0, seed=9)
    cal = MagCalibrator()
    keep = (raw - raw.mean(axis=0))[:, 2] > -10.0  # never point the field far down the board z axis
    feed(cal, raw[keep], accel[keep], t[keep])
    p = cal.progress
    assert p.gaps_pct > 5 and sum(1 for f in p.region_filled if not f) > 5
    d = np.array(p.suggested_direction)
    assert d.shape == (3,) and math.isclose(np.linalg.norm(d), 1.0, rel_tol=1e-9)
    filled = np.array(p.region_centres)[list(p.region_filled)]
    assert np.max(filled @ d) < 0.95  # far from every filled region


def test_inclination_from_specific_force():
    b = np.array([[0.0, 24.0, -41.57]])  # ENU-like: dips 60° below the horizontal
    a = np.array([[0.0, 0.0, 1.0]])  # at rest, +1 g up
    assert inclination_deg(b, a) == pytest.approx(60.0, abs=0.05)
    assert inclination_deg(b, np.array([[np.nan] * 3])) is None
    assert inclination_deg(b, np.array([[0.0, 0.0, 3.0]])) is None  # not at rest
