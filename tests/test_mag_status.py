"""The magnetometer's use for the heading is one value (MagStatus) in every kalman9 Orientation, the fuse/export column and the page."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from studio.cli import main
from studio.fusion import make_estimator
from studio.samples import Sample

FIELD_UT, DIP_DEG = 48.0, 65.0
"""A flat, still board facing north in a 48 µT field dipping 65° (the board's z is up: the field points down and north)."""
EARTH = (FIELD_UT * math.cos(math.radians(DIP_DEG)), 0.0, -FIELD_UT * math.sin(math.radians(DIP_DEG)))
MAGNET = tuple(3.0 * v for v in EARTH)  # a magnet by the board: the field triples, the direction stays
RATE_HZ = 100.0


def _arrays(seconds_clean=5.0, seconds_magnet=3.0, seconds_after=2.0):
    n1, n2, n3 = (int(s * RATE_HZ) for s in (seconds_clean, seconds_magnet, seconds_after))
    n = n1 + n2 + n3
    t = np.arange(n) / RATE_HZ
    acc = np.tile([0.0, 0.0, 1.0], (n, 1))
    gyr = np.zeros((n, 3))
    mag = np.tile(EARTH, (n, 1))
    mag[n1:n1 + n2] = MAGNET
    return t, acc, gyr, mag, n1, n2


def _live(t, acc, gyr, mag):
    est = make_estimator("kalman9", "NED")
    return [est.update(Sample(t_s=float(t[i]), accel_g=tuple(acc[i]), gyro_dps=tuple(gyr[i]), mag_ut=tuple(mag[i])))
            for i in range(len(t))]


def test_a_disturbance_is_one_value_with_figures_and_since_when():
    t, acc, gyr, mag, n1, n2 = _arrays()
    out = _live(t, acc, gyr, mag)
    clean = out[n1 - 1].mag_status
    assert clean is not None and not clean.disturbed and clean.reason == "" and clean.since_s is None
    assert clean.field_ut == pytest.approx(FIELD_UT, rel=1e-6)
    assert clean.dip_deg == pytest.approx(DIP_DEG, abs=1e-6)
    held = out[n1 + n2 - 1].mag_status
    assert held.disturbed
    assert held.field_ut == pytest.approx(3 * FIELD_UT, rel=1e-6)  # what is measured now
    assert held.reference_field_ut == pytest.approx(FIELD_UT, rel=1e-3)  # what was learned before
    assert held.dip_deg == pytest.approx(DIP_DEG, abs=1e-6)
    # the disturbance began with the first magnet reading, at 5 s; one fusion period (25 ms) of slack
    assert held.since_s == pytest.approx(t[n1], abs=0.026)
    assert "|B| is 144.0 µT" in held.reason
    assert not out[-1].mag_status.disturbed and out[-1].mag_status.since_s is None
    # the heading held still on the gyro through it
    before = out[n1 - 1].yaw_deg
    assert max(abs((o.yaw_deg - before + 180.0) % 360.0 - 180.0) for o in out[n1:n1 + n2]) < 0.5


def test_the_6dof_filter_keeps_no_mag_status():
    t, acc, gyr, mag, _, _ = _arrays(1.0, 0.0, 0.0)
    est = make_estimator("kalman6", "NED")
    o = [est.update(Sample(t_s=float(t[i]), accel_g=tuple(acc[i]), gyro_dps=tuple(gyr[i]))) for i in range(len(t))][-1]
    assert o.mag_status is None


def test_the_batch_column_is_the_live_flag_row_for_row():
    t, acc, gyr, mag, n1, n2 = _arrays()
    live = np.array([np.nan if o is None else float(o.mag_status.disturbed) for o in _live(t, acc, gyr, mag)])
    res = make_estimator("kalman9", "NED").update_batch(t, acc, gyr, mag)
    col = res.columns["mag_disturbed"]
    np.testing.assert_array_equal(np.isnan(col), np.isnan(live))
    np.testing.assert_array_equal(col[~np.isnan(col)], live[~np.isnan(live)])
    assert col[n1 + 10:n1 + n2].min() == 1.0 and col[n1 - 1] == 0.0


def write_sample_csv(path, t, acc, gyr, mag) -> None:
    """The arrays as a studio CSV of samples (every number round-trips)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "accel_x_g", "accel_y_g", "accel_z_g", "gyro_x_dps", "gyro_y_dps", "gyro_z_dps",
                    "mag_x_ut", "mag_y_ut", "mag_z_ut"])
        for i in range(len(t)):
            w.writerow([repr(float(v)) for v in (t[i], *acc[i], *gyr[i], *mag[i])])


def test_fuse_adds_the_column_only_when_asked(tmp_path):
    t, acc, gyr, mag, n1, n2 = _arrays()
    src = tmp_path / "in.csv"
    write_sample_csv(src, t, acc, gyr, mag)
    plain, flagged = tmp_path / "plain.csv", tmp_path / "flagged.csv"
    assert main(["fuse", str(src), "-a", "kalman9", "-o", str(plain)]) == 0
    assert main(["fuse", str(src), "-a", "kalman9", "--mag-status", "-o", str(flagged)]) == 0
    with open(plain) as f:
        assert "mag_disturbed" not in next(csv.reader(f))  # the documented columns stay as they are
    with open(flagged) as f:
        rows = list(csv.reader(f))
    assert rows[0][-1] == "mag_disturbed"
    flags = [r[-1] for r in rows[1:]]
    assert flags[n1 + n2 - 1] == "1" and flags[n1 - 1] == "0"


def test_the_page_says_why_the_heading_holds_still():
    from dataclasses import replace

    from studio.pipeline import Pipeline
    from web.tabs.fusion import angles_html

    t, acc, gyr, mag, n1, n2 = _arrays()
    o = _live(t, acc, gyr, mag)[n1 + n2 - 1]
    snap = replace(Pipeline().snapshot(), algorithm="kalman9", orientations={"kalman9": o})
    _, extras = angles_html(snap)
    assert "heading held on the gyro since t = 5.0 s" in extras and "144.0 µT" in extras


def test_the_page_says_the_board_turns_fast():
    from dataclasses import replace

    from studio.pipeline import Pipeline
    from web.tabs.fusion import angles_html

    est = make_estimator("kalman9", "NED")
    o = None
    for i in range(300):  # 3 s flat, then 1 s spinning at 400 °/s about the vertical
        w = 400.0 if i >= 200 else 0.0
        yaw = math.radians(400.0 * max(0, i - 200) / 100.0)
        o = est.update(Sample(t_s=i / 100.0, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, w),
                              mag_ut=(20.0 * math.cos(yaw), -20.0 * math.sin(yaw), 40.0))) or o
    snap = replace(Pipeline().snapshot(), algorithm="kalman9", orientations={"kalman9": o})
    _, extras = angles_html(snap)
    assert "turning fast (" in extras and o.kalman.turn_rate_dps > 300  # 0.5 s low-pass, 1 s in: 86 %
