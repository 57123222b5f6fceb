"""Still spans at any rate and length (issue 27, item 4): windows in samples as well as seconds, a slowly
wandering bias is not motion, short still spans are evaluated with a warning, magnetometer-only records
are judged too.

The slow record is an oscillator-like 1 Hz frequency record made with allantools' own noise generators
(white FM plus a random-walk wander), and its Allan deviation is checked against allantools' oadev. The
short span is a real BROAD recording (CC-BY-4.0, Laidig et al. 2021): 130–168 s of trial 01, a rotation
that ends in a rest (motion capture shows the rest from 161 s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from studio.analysis.session import SessionArrays
from studio.analysis.span import evaluate_still_span
from studio.analysis.still import StillParams, still_span, window_samples
from tests.test_still_span import BROAD, board, session

allantools = pytest.importorskip("allantools")


def _arrays(t, accel=None, gyro=None, mag=None) -> SessionArrays:
    n = len(t)
    nan, nan3 = np.full(n, np.nan), np.full((n, 3), np.nan)
    return SessionArrays(t, nan, nan, nan3 if accel is None else accel, nan3 if gyro is None else gyro,
                         nan3 if mag is None else mag, nan, nan)


@pytest.fixture(scope="module")
def oscillator():
    """19,981 s at 1 Hz: white FM of 1e-3 (in the gyro column's unit) and a random-walk wander that
    drifts by many times the white σ over the record but little within a couple of minutes."""
    n = 19_981
    np.random.seed(27)  # allantools' generators draw from numpy's global generator
    white = np.asarray(allantools.noise.white(n), dtype=float)
    walk = np.cumsum(np.asarray(allantools.noise.white(n), dtype=float)) * 0.06
    y = 1e-3 * (white / np.std(white) + walk)
    gyro = np.column_stack([y, 0.7 * y[::-1], np.roll(y, 5000)])
    return np.arange(n, dtype=float), gyro


def test_a_1hz_window_holds_samples_not_one_second():
    assert window_samples(1.0) == 25 and window_samples(100.0) == 100 and window_samples(1000.0) == 1000


def test_a_slow_record_with_a_wandering_bias_is_evaluated_whole(oscillator):
    t, gyro = oscillator
    slow = np.convolve(gyro[:, 0], np.ones(500) / 500, "valid")
    assert np.ptp(slow) > 3e-3  # the wander alone goes far beyond three white σ over the record
    span = still_span(t, None, gyro)
    assert span.usable and span.moved_s == () and span.duration_s == t[-1]
    result = evaluate_still_span(_arrays(t, gyro=gyro))
    axis = result.evaluation.sensors["gyro"].axes[0]
    assert axis.samples == len(t)
    taus, adev, _, _ = allantools.oadev(gyro[:, 0], rate=1.0, data_type="freq", taus=axis.taus_s)[:4]
    np.testing.assert_allclose(axis.adev, adev, rtol=1e-9)
    assert axis.taus_s[-1] > 1000.0  # the long-τ part of the curve, the point of an oscillator record


def test_a_slow_record_still_sees_a_real_turn(oscillator):
    t, gyro = oscillator
    turned = gyro.copy()
    turned[10_000:10_040, 2] += 20e-3  # 40 s at twenty white σ: a turn, not a wander
    span = still_span(t, None, turned)
    assert span.moved_s and all(a <= 10_040 and b >= 10_000 for a, b in span.moved_s)
    assert span.duration_s > 9_000


def test_a_still_span_under_10_s_is_evaluated_with_a_warning_on_real_data():
    import scipy.io

    trial = scipy.io.loadmat(BROAD / "01_undisturbed_slow_rotation_A.mat")
    rate = float(np.ravel(trial["sampling_rate"])[0])
    keep = slice(int(130 * rate), int(168 * rate))
    n = keep.stop - keep.start
    t = np.arange(n) / rate
    accel = trial["imu_acc"][keep] / 9.80665
    gyro = np.degrees(trial["imu_gyr"][keep])
    result = evaluate_still_span(_arrays(t, accel, gyro))
    assert result.error is None, result.error
    first, last = result.span_s
    assert 5.0 <= last - first < 10.0 and last > 36.0
    obj = result.evaluation.sensors["gyro"].to_json()
    assert all(0.05 < s < 0.5 for s in obj["std_dps"])  # BROAD's resting gyro: ~0.1 °/s
    assert any("marked unreliable" in n and "τ = 1 s" in n for n in result.notes)
    assert set(result.unreliable) >= {"arw_deg_rthr", "vrw_mps_rthr", "rrw_dph_rthr"}


def test_pauses_of_a_few_seconds_are_still_refused():
    t, accel, gyro = board(40.0, tuple((s, s + 1.0) for s in np.arange(4.0, 40.0, 5.0)))
    span = still_span(t, accel, gyro)
    assert not span.usable and "never still for 10 s" in span.reason and "5 s" in span.reason


def test_a_magnetometer_only_record_is_checked_for_motion():
    rng = np.random.default_rng(5)
    t = np.arange(12_000) / 100.0
    mag = rng.normal(0.0, 0.1, (12_000, 3)) + [20.0, 5.0, -40.0]
    turning = (t >= 80.0) & (t < 90.0)
    angle = np.radians(90.0) * (t[turning] - 80.0) / 10.0
    mag[turning, 0] = 20.0 * np.cos(angle) + rng.normal(0.0, 0.1, turning.sum())
    mag[turning, 1] = 20.0 * np.sin(angle) + rng.normal(0.0, 0.1, turning.sum())
    mag[t >= 90.0, :2] = [0.0, 20.0] + rng.normal(0.0, 0.1, ((t >= 90.0).sum(), 2))
    span = still_span(t, None, None, StillParams(), mag_ut=mag)
    assert span.judged_by == ("mag",) and span.usable and span.end_s <= 80.0 and span.start_s == 0.0
    result = evaluate_still_span(_arrays(t, mag=mag))
    assert result.span_s[1] <= 80.0 and "moved" in result.notes[0]
