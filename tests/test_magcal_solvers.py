"""Magnetic solvers, quality figures, the calibration value, the MotionCal packet and the per-board store."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_protocol.motioncal import crc16_a001, decode_calibration_packet
from studio.calibration import store
from studio.calibration.export import motioncal_packet
from studio.calibration.magnetic import (
    MagCalibration,
    MagFit,
    MagFitRejection,
    fit_robust,
    gross_outlier_mask,
    principal_spread,
    solve,
)
from studio.calibration.quality import (
    REGION_CENTRES,
    gaps_pct,
    quality_of,
    region_of,
    regions_of,
    suggest_direction,
)


def sphere_dirs(n, rng):
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def distorted(n, rng, b=48.0, noise=0.0, model=10):
    """Raw readings m = W·b_dir·B + V for a random symmetric W (gains 0.85–1.15, off-diagonals ±0.08)."""
    v = rng.uniform(-1000, 1000, 3)
    w = np.diag(rng.uniform(0.85, 1.15, 3))
    if model == 10:
        off = rng.uniform(-0.08, 0.08, 3)
        w[0, 1] = w[1, 0] = off[0]
        w[0, 2] = w[2, 0] = off[1]
        w[1, 2] = w[2, 1] = off[2]
    if model == 4:
        w = np.eye(3)
    raw = sphere_dirs(n, rng) * b @ w.T + v + rng.normal(0, noise, (n, 3)) if noise else sphere_dirs(n, rng) * b @ w.T + v
    k = np.linalg.det(w) ** (1 / 3)
    return raw, v, np.linalg.inv(w) * k, b * k


@pytest.mark.parametrize("model", [4, 7, 10])
def test_exact_recovery_noise_free(model):
    raw, v, inv_w, b = distorted(300, np.random.default_rng(model), model=model)
    fit = solve(raw, model)
    assert isinstance(fit, MagFit) and fit.model == model
    assert np.allclose(fit.hard_iron_ut, v, atol=1e-6)
    assert np.allclose(fit.soft_iron_inv, inv_w, atol=1e-8)
    assert fit.field_ut == pytest.approx(b, abs=1e-6)
    assert fit.fit_error_pct < 1e-6
    w = np.array(fit.soft_iron_inv)
    assert np.allclose(w, w.T) and np.linalg.det(w) == pytest.approx(1.0, abs=1e-12)


def test_fit_error_is_nxp_definition():
    rng = np.random.default_rng(3)
    raw, *_ = distorted(500, rng, noise=1.0)
    for model in (4, 7, 10):
        fit = solve(raw, model)
        a = np.array(fit.soft_iron_inv).T @ np.array(fit.soft_iron_inv)
        d = raw - np.array(fit.hard_iron_ut)
        r = np.einsum("ij,jk,ik->i", d, a, d) - fit.field_ut ** 2
        expected = 50.0 * math.sqrt(np.mean(r ** 2)) / fit.field_ut ** 2
        assert fit.fit_error_pct == pytest.approx(expected, rel=1e-9)


def test_four_element_matches_plain_normal_equations():
    rng = np.random.default_rng(4)
    raw = sphere_dirs(200, rng) * 50 + [10.0, -20.0, 30.0] + rng.normal(0, 0.5, (200, 3))
    x = np.column_stack([raw, np.ones(len(raw))])
    beta = np.linalg.solve(x.T @ x, x.T @ np.sum(raw ** 2, axis=1))
    v = beta[:3] / 2
    fit = solve(raw, 4)
    assert np.allclose(fit.hard_iron_ut, v, atol=1e-9)
    assert fit.field_ut == pytest.approx(math.sqrt(beta[3] + v @ v), rel=1e-9)


def test_noisy_phone_like_accuracy():
    raw, v, inv_w, b = distorted(2000, np.random.default_rng(5), noise=1.0)
    fit = solve(raw, 10)
    assert np.linalg.norm(np.array(fit.hard_iron_ut) - v) < 0.25
    assert abs(fit.field_ut - b) < 0.25
    assert np.linalg.norm(np.array(fit.soft_iron_inv) - inv_w) / np.linalg.norm(inv_w) < 0.005


def test_planar_points_are_rejected_with_a_reason():
    rng = np.random.default_rng(6)
    ang = rng.uniform(0, 2 * np.pi, 300)
    circle = np.column_stack([40 * np.cos(ang), 40 * np.sin(ang), np.full(300, 25.0)]) + [100, 0, 0]
    for model in (4, 7, 10):
        res = solve(circle, model)
        assert isinstance(res, MagFitRejection) and res.reasons
        assert all(isinstance(r, str) and r for r in res.reasons)


@pytest.mark.parametrize("points", [
    np.zeros((0, 3)),
    np.tile([30.0, -5.0, 20.0], (500, 1)),
    np.full((50, 3), np.nan),
    np.array([[1.0, 2.0, 3.0]] * 3),
    np.column_stack([np.linspace(0, 10, 100)] * 3),
])
@pytest.mark.parametrize("model", [4, 7, 10])
def test_degenerate_input_gives_rejection_not_nan(points, model):
    res = solve(points, model)
    assert isinstance(res, MagFitRejection) and res.reasons
    res, mask = fit_robust(points, model)
    assert isinstance(res, MagFitRejection) and len(mask) == len(points)


def test_robust_fit_ignores_nan_rows_and_spikes():
    rng = np.random.default_rng(7)
    raw, v, inv_w, b = distorted(800, rng, noise=1.0)
    bad = raw.copy()
    bad[rng.choice(800, 40, replace=False)] = np.nan
    bad[rng.choice(800, 20, replace=False)] = 1e9
    idx = rng.choice(800, 15, replace=False)
    bad[idx] += rng.uniform(150, 400, (15, 3)) * rng.choice([-1, 1], (15, 3))
    fit, inliers = fit_robust(bad, 10)
    assert isinstance(fit, MagFit)
    assert not inliers[idx].any()
    assert np.linalg.norm(np.array(fit.hard_iron_ut) - v) < 0.5
    assert fit.outliers >= 35


def test_unknown_model_and_wrong_shapes():
    assert isinstance(solve(np.zeros((10, 3)), 5), MagFitRejection)
    assert isinstance(solve([1.0, 2.0], 4), MagFitRejection)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                                      st.floats(-1e3, 1e3))] * 3), min_size=0, max_size=60),
       st.sampled_from([4, 7, 10]))
def test_fuzz_solvers_never_raise_or_return_nan(rows, model):
    pts = np.array(rows, dtype=float).reshape(-1, 3)
    res, _ = fit_robust(pts, model)
    if isinstance(res, MagFit):
        values = list(res.hard_iron_ut) + [c for r in res.soft_iron_inv for c in r] + [res.field_ut, res.fit_error_pct]
        assert all(math.isfinite(c) for c in values)
    else:
        assert res.reasons


def test_gross_outlier_mask_and_spread():
    rng = np.random.default_rng(8)
    pts = sphere_dirs(300, rng) * 50 + 500
    pts[:3] = [1e6, 0, 0]
    mask = gross_outlier_mask(pts)
    assert mask[:3].all() and not mask[3:].any()
    s = principal_spread(sphere_dirs(3000, rng) * 48)
    assert s[0] == pytest.approx(48 / math.sqrt(3), rel=0.05) and s[2] == pytest.approx(48 / math.sqrt(3), rel=0.05)


# --- quality -------------------------------------------------------------------------------------------------

def test_region_centres_fall_in_their_own_region():
    assert len(REGION_CENTRES) == 100
    for i, c in enumerate(REGION_CENTRES):
        assert region_of(*c) == i
        assert math.isclose(math.hypot(*c), 1.0, rel_tol=1e-12)
    assert regions_of(np.array(REGION_CENTRES)).tolist() == list(range(100))


def test_regions_are_equal_area_and_vectorised_matches_scalar():
    d = sphere_dirs(200_000, np.random.default_rng(9))
    reg = regions_of(d)
    counts = np.bincount(reg, minlength=100)
    assert np.all(np.abs(counts / len(d) - 0.01) < 0.0012)
    assert [region_of(*p) for p in d[:500]] == reg[:500].tolist()


def test_quality_figures():
    rng = np.random.default_rng(10)
    full = sphere_dirs(2000, rng) * 48
    q = quality_of(full)
    assert q.gaps_pct == 0.0 and q.variance_pct < 1e-9 and q.wobble_pct < 1.5
    shifted = quality_of(full + [5.0, 0, 0])
    assert shifted.wobble_pct > 2.5 * max(q.wobble_pct, 1.0) and shifted.variance_pct > 3.0
    half = quality_of(full[full[:, 2] > 0])
    assert 45 <= half.gaps_pct <= 55
    assert quality_of(np.zeros((0, 3))).gaps_pct == 100.0
    assert gaps_pct([1] * 100) == pytest.approx(20.0) and gaps_pct([2] * 100) == pytest.approx(1.0)


def test_suggest_direction_points_into_the_biggest_hole():
    d = sphere_dirs(5000, np.random.default_rng(11))
    q = quality_of(d[d[:, 2] > -0.2])
    sug = suggest_direction(q.region_counts)
    assert sug is not None and sug[2] < -0.9
    assert suggest_direction(quality_of(d).region_counts) is None


# --- value type, export, store ------------------------------------------------------------------------------

def _cal():
    return MagCalibration(10, (12.5, -3.25, 40.0), ((1.01, 0.02, -0.01), (0.02, 0.98, 0.03), (-0.01, 0.03, 1.0)),
                          47.5, 2.1, 0.4, 2.0, 0.5, 62.0, 800, "2025-01-01T00:00:00Z")


def test_calibration_json_round_trip_and_apply():
    c = _cal()
    text = json.dumps(c.to_json())
    back = MagCalibration.from_json(json.loads(text))
    assert back == c
    assert "invW" in c.to_json()["convention"]
    m = np.array([50.0, 10.0, -20.0])
    expect = np.array(c.soft_iron_inv) @ (m - np.array(c.hard_iron_ut))
    assert np.allclose(c.apply(m), expect) and np.allclose(c.apply_array(m[None]), expect)
    for bad in ({}, {"hard_iron_ut": [1, 2], "soft_iron_inv": np.eye(3).tolist(), "field_ut": 1},
                {**c.to_json(), "field_ut": float("nan")}, {**c.to_json(), "model": 5}):
        with pytest.raises(ValueError):
            MagCalibration.from_json(bad)


def test_motioncal_packet_layout_and_crc():
    c = _cal()
    pkt = motioncal_packet(c, accel_offset_g=(0.01, 0.02, 0.03), gyro_offset_dps=(1.0, 2.0, 3.0))
    assert len(pkt) == 68 and pkt[:2] == b"\x75\x54"
    assert crc16_a001(pkt) == 0
    f = np.frombuffer(pkt[2:66], dtype="<f4")
    expect = [0.01, 0.02, 0.03, 1, 2, 3, 12.5, -3.25, 40.0, 47.5, 1.01, 0.98, 1.0, 0.02, -0.01, 0.03]
    assert np.allclose(f, expect, atol=1e-6)
    decoded = decode_calibration_packet(pkt)
    assert np.allclose(decoded.hard_iron_ut, c.hard_iron_ut)
    corrupted = bytearray(pkt)
    corrupted[10] ^= 1
    assert crc16_a001(bytes(corrupted)) != 0
    with pytest.raises(ValueError):
        motioncal_packet(MagCalibration(field_ut=float("nan")))


def test_store_round_trip_history_and_other_sections(tmp_path):
    c = _cal()
    assert store.load_magnetic("nxp-board-7", tmp_path) == (None, None)
    store.save_section("nxp-board-7", "accel", {"offset_g": [0.0, 0.0, 0.01]}, tmp_path)
    path = store.save_magnetic("nxp-board-7", c, tmp_path)
    c2 = MagCalibration(4, (1.0, 2.0, 3.0), c.soft_iron_inv, 50.0, 3.0)
    store.save_magnetic("nxp-board-7", c2, tmp_path)
    loaded, err = store.load_magnetic("nxp-board-7", tmp_path)
    assert err is None and loaded == c2
    assert store.magnetic_history("nxp-board-7", tmp_path) == [c]
    doc = json.loads(path.read_text(encoding="utf-8"))
    cur = doc["sections"]["magnetic"]["current"]
    assert cur["convention"] == "mag_cal = invW · (mag_raw − V)" and cur["units"]["hard_iron_ut"] == "µT"
    assert "saved_utc" in cur and cur["points_used"] == 0
    assert store.load_section("nxp-board-7", "accel", tmp_path)[0]["offset_g"] == [0.0, 0.0, 0.01]


def test_store_directory_from_env_and_bad_files(tmp_path, monkeypatch):
    monkeypatch.setenv("STUDIO_CAL_DIR", str(tmp_path / "cals"))
    assert store.default_store_dir() == tmp_path / "cals"
    store.save_magnetic("a/b", _cal())
    assert (tmp_path / "cals" / "a%2Fb.json").exists()  # one file per key: "a_b" has its own
    (tmp_path / "cals" / "broken.json").write_text("{not json", encoding="utf-8")
    cal, err = store.load_magnetic("broken")
    assert cal is None and "unreadable" in err
    store.save_magnetic("broken", _cal())  # moves the bad file aside, never crashes
    assert store.load_magnetic("broken")[0] == _cal()
    assert (tmp_path / "cals" / "broken.json.bad").exists()
