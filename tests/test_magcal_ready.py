"""When the live magnetic calibration is "ready: accept it", and the expected earth field it is judged by.

Ready means: a calibration in use, every MotionCal figure below its "Send Cal" limit (READY_LIMITS), and a
plausible field B (15–80 µT, and within 10 % of the expected field when one is given). No figure gets a ✓
while B is implausible or the gaps exceed 50 %. The expected field comes from the user (µT) or from the
World Magnetic Model at a location (pygeomag), checked here against NOAA's published WMM2025 test values.
"""

from __future__ import annotations

import time
from datetime import date, datetime

import numpy as np
import pytest

from studio.calibration.earthfield import ExpectedField, expected_field, expected_field_from_args
from studio.calibration.magcal import FIGURES, MagCalibrator, MagCalParams, MagCalState
from studio.calibration.quality import READY_LIMITS
from studio.calibration.session import CalibrationSession, state_label
from studio.pipeline import Command, Pipeline, PipelineParams
from studio.samples import BoardInfo, Sample
from studio.simulator import BoardParams, SimBoard
from studio.transports.base import TransportInfo
from tests.waiting import wait_until

# NOAA NCEI's test values for WMM2025 (WMM2025_TEST_VALUES.txt, published with the WMM2025 report,
# December 2024): decimal year, height above the WGS 84 ellipsoid (km), geodetic latitude and longitude (°),
# then F (nT), I and D (°). Longitude 240 is written −120 here. Copied from the published table as quoted
# in two independent public WMM implementations' test suites (their rows agree digit for digit).
NOAA_WMM2025 = [
    (2025.0, 0, 80, 0, 55178.5, 83.21, 1.28),
    (2025.0, 0, 0, 120, 41064.3, -14.93, -0.16),
    (2025.0, 0, -80, -120, 54698.2, -72.00, 68.78),
    (2025.0, 100, 80, 0, 52964.9, 83.26, 0.85),
    (2025.0, 100, 0, 120, 39032.1, -15.08, -0.15),
    (2025.0, 100, -80, -120, 52035.0, -72.19, 68.21),
    (2027.5, 0, 80, 0, 55253.9, 83.24, 2.59),
    (2027.5, 0, 0, 120, 41036.9, -14.65, -0.24),
    (2027.5, 0, -80, -120, 54474.2, -71.92, 68.49),
    (2027.5, 100, 80, 0, 53034.3, 83.29, 2.16),
    (2027.5, 100, 0, 120, 39007.4, -14.81, -0.23),
    (2027.5, 100, -80, -120, 51825.7, -72.10, 67.93),
]


def _moment(decimal_year: float) -> datetime:
    year = int(decimal_year)
    start, end = datetime(year, 1, 1), datetime(year + 1, 1, 1)
    return start + (end - start) * (decimal_year - year)


# --- the expected field ------------------------------------------------------------------------------------

@pytest.mark.parametrize("year, alt_km, lat, lon, f_nt, incl, decl", NOAA_WMM2025)
def test_the_world_magnetic_model_matches_noaas_published_test_values(year, alt_km, lat, lon, f_nt, incl, decl):
    e = expected_field(lat, lon, alt_km, _moment(year))
    assert e.field_ut == pytest.approx(f_nt / 1000.0, abs=0.00006)  # the table's 0.1 nT rounding
    assert e.inclination_deg == pytest.approx(incl, abs=0.006)
    assert e.declination_deg == pytest.approx(decl, abs=0.006)
    assert "World Magnetic Model (WMM-2025)" in e.source


def test_a_location_gives_the_field_and_dip_of_that_place():
    seattle = expected_field(47.6205, -122.3493, 0.0, date(2025, 4, 1))
    assert 50.0 < seattle.field_ut < 55.0 and 65.0 < seattle.inclination_deg < 72.0
    assert seattle.declination_deg == pytest.approx(15.07, abs=0.05)  # pygeomag's documented Space Needle value
    # northern dips are positive, southern negative, and the field is strongest near the poles
    south = expected_field(-45.0, 170.0, 0.0, date(2026, 1, 1))
    equator = expected_field(0.0, 120.0, 0.0, date(2026, 1, 1))
    assert south.inclination_deg < -50.0 and abs(equator.inclination_deg) < 30.0
    assert equator.field_ut < seattle.field_ut
    # everywhere on a 15° grid (both ends of the date line too) the earth's field is 22–67 µT
    for lat in range(-90, 91, 15):
        for lon in range(-180, 181, 30):
            assert 22.0 < expected_field(lat, lon, 0.0, date(2026, 6, 1)).field_ut < 67.0
    # another epoch's coefficients are used for an earlier date
    assert "WMM-2020" in expected_field(51.5, -0.1, 0.0, date(2021, 6, 1)).source


@pytest.mark.parametrize("args, words", [
    ({"field_ut": float("nan")}, "finite"),
    ({"field_ut": float("inf")}, "finite"),
    ({"field_ut": 5.0}, "between 15 and 80"),
    ({"field_ut": 120.0}, "between 15 and 80"),
    ({"field_ut": "strong"}, "number"),
    ({"lat_deg": 91.0, "lon_deg": 0.0}, "latitude"),
    ({"lat_deg": -90.5, "lon_deg": 0.0}, "latitude"),
    ({"lat_deg": 10.0, "lon_deg": 181.0}, "longitude"),
    ({"lat_deg": float("nan"), "lon_deg": 0.0}, "finite"),
    ({"lat_deg": 10.0}, "longitude"),
    ({"lat_deg": 10.0, "lon_deg": 0.0, "alt_km": 1500.0}, "kilometres"),
    ({"lat_deg": 10.0, "lon_deg": 0.0, "field_ut": 48.0}, "not both"),
    ({"lat_deg": 10.0, "lon_deg": 0.0, "date": "yesterday"}, "YYYY-MM-DD"),
])
def test_the_mag_expected_arguments_are_checked_in_plain_words(args, words):
    with pytest.raises(ValueError, match=words):
        expected_field_from_args(args)


def test_the_mag_expected_arguments_give_a_field_or_clear_it():
    assert expected_field_from_args({"field_ut": 48}) == ExpectedField(48.0)
    where = expected_field_from_args({"lat_deg": 80, "lon_deg": 0, "alt_km": 0, "date": "2025-01-01"})
    assert where.field_ut == pytest.approx(55.1785, abs=0.001) and where.inclination_deg == pytest.approx(83.21, abs=0.01)
    assert expected_field_from_args({}) is None and expected_field_from_args({"field_ut": None}) is None
    with pytest.raises(ValueError):
        MagCalParams(expected_field=200.0)


# --- readiness on synthetic clouds ---------------------------------------------------------------------------

def cloud(b_ut, n=3000, seed=0, hard_iron=(310.0, -120.0, 640.0), noise_ut=0.3, min_x=None):
    """Raw readings of a field of `b_ut` turned in a random walk over the sphere (or only where x > min_x)."""
    rng = np.random.default_rng(seed)
    d = np.sin(np.cumsum(rng.normal(size=(n, 3)) * 0.08, axis=0) + rng.normal(size=3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if min_x is not None:
        d = d[d[:, 0] > min_x]
    return d * b_ut + np.array(hard_iron) + rng.normal(0.0, noise_ut, d.shape)


def run(cal: MagCalibrator, raw, every=20):
    progress = []
    for i, m in enumerate(raw):
        cal.add(m, None, i / 100.0)
        if i % every == every - 1:
            progress.append(cal.step())
    progress.append(cal.step(force=True))
    return progress


def test_a_36_ut_fit_is_not_ready_when_48_ut_is_expected():
    cal = MagCalibrator(MagCalParams(expected_field=48.0))
    p = run(cal, cloud(36.0))[-1]
    assert p.state is MagCalState.VALID and p.field_ut == pytest.approx(36.0, abs=0.3)
    # every MotionCal figure is fine: only the field tells this calibration is wrong
    assert p.fit_error_pct < 5 and p.gaps_pct < 15 and p.variance_pct < 4.5 and p.wobble_pct < 4
    assert not p.ready and not p.figures_trusted
    assert dict(p.figure_passes) == dict.fromkeys(FIGURES, False), "no ✓ while B is implausible"
    assert p.field_error_pct == pytest.approx(-25.0, abs=1.0)
    why = [r for r in p.ready_reasons if "µT" in r]
    assert len(why) == 1 and "36.0 µT" in why[0] and "48.0 µT" in why[0] and "given by the user" in why[0]
    # the same calibration without (or with a matching) expected field is ready: the field was the reason
    cal.set_expected_field(None)
    assert cal.progress.ready and cal.progress.ready_reasons == ()
    cal.set_expected_field(37.0)
    assert cal.progress.ready and cal.progress.field_error_pct == pytest.approx(-2.7, abs=1.0)
    cal.set_expected_field(ExpectedField(45.0, 60.0, 1.0, "the World Magnetic Model (test)"))
    assert not cal.progress.ready and "World Magnetic Model (test)" in " ".join(cal.progress.ready_reasons)


def test_a_field_no_earth_has_is_never_ready():
    p = run(MagCalibrator(), cloud(12.0, noise_ut=0.1))[-1]
    assert p.state is MagCalState.VALID and p.field_ut == pytest.approx(12.0, abs=0.3)  # NXP accepts 10–90 µT
    assert p.fit_error_pct < 5 and p.gaps_pct < 15
    assert not p.ready and not any(p.figure_passes.values())
    assert any("12.0 µT" in r and "15–80 µT" in r for r in p.ready_reasons)


def test_no_figure_passes_while_more_than_half_the_sphere_is_missing():
    cal = MagCalibrator()
    p = run(cal, cloud(48.0, n=8000, min_x=0.3))[-1]
    assert p.state is MagCalState.VALID and p.gaps_pct > 55
    # the fit error, variance and wobble would get a ✓ on their own: the gaps withhold it
    assert p.fit_error_pct < READY_LIMITS["fit_error_pct"] and p.variance_pct < READY_LIMITS["variance_pct"]
    assert p.wobble_pct < READY_LIMITS["wobble_pct"]
    assert not p.ready and not p.figures_trusted and not any(p.figure_passes.values())
    assert any(r.startswith(f"Gaps are {p.gaps_pct:.0f} %") and "50 %" in r for r in p.ready_reasons)


def test_figure_passes_follow_the_limits_once_the_figures_can_be_trusted():
    assert dict(READY_LIMITS) == {"gaps_pct": 15.0, "variance_pct": 4.5, "wobble_pct": 4.0, "fit_error_pct": 5.0}
    assert set(FIGURES) == set(READY_LIMITS) | {"field_ut"}
    cal = MagCalibrator()
    seen_partial = False
    for p in run(cal, cloud(48.0, n=6000, seed=3)):
        if not p.figures_trusted:
            assert not any(p.figure_passes.values())
            continue
        assert p.figure_passes["field_ut"]
        values = {"gaps_pct": p.gaps_pct, "variance_pct": p.variance_pct, "wobble_pct": p.wobble_pct,
                  "fit_error_pct": p.fit_error_pct}
        for key, limit in READY_LIMITS.items():
            assert p.figure_passes[key] == (values[key] < limit)
        assert p.ready == all(p.figure_passes.values())
        assert p.ready == (p.ready_reasons == ())
        seen_partial |= not p.ready
    assert seen_partial, "the run must show trusted figures before all of them pass"
    assert p.ready


def test_the_figures_limits_cannot_be_changed_by_accident():
    with pytest.raises(TypeError):
        READY_LIMITS["gaps_pct"] = 90.0  # type: ignore[index]


# --- a simulated tumble through the session, as the page sees it ----------------------------------------

@pytest.fixture(scope="module")
def tumble_views():
    """(board time, view) every step of a 130 s simulated tumble (seed 0), with 48 µT expected."""
    board = SimBoard(BoardParams(profile="tumble", seed=0))
    session = CalibrationSession(store_dir=None)
    session.set_expected_field(48.0)
    session.start()
    out = []
    for i in range(board.duration_samples(130.0)):
        r = board.step()
        session.apply(Sample(r.t_s, accel_g=r.accel_g, gyro_dps=r.gyro_dps, mag_ut=r.mag_ut))
        if i % session.step_every == session.step_every - 1:
            out.append((r.t_s, session.view()))
    return board, out


def test_a_simulated_tumble_reaches_ready(tumble_views):
    board, views = tumble_views
    ready_at = next(t for t, v in views if v.progress.ready)
    assert 30.0 < ready_at < 130.0
    t, last = views[-1]
    p = last.progress
    assert p.ready and p.ready_reasons == () and all(p.figure_passes.values())
    assert state_label(last) == "ready: accept it"
    truth_b = board.sensor_params.field_ut * np.linalg.det(np.array(board.sensor_params.soft_iron)) ** (1 / 3)
    assert p.field_ut == pytest.approx(truth_b, rel=0.01) and last.expected_field == ExpectedField(48.0)
    assert np.linalg.norm(np.subtract(last.magnetic.hard_iron_ut, board.sensor_params.hard_iron_ut)) < 1.0
    for t, v in views:
        p = v.progress
        if p.ready:  # ready only ever with every figure under its limit and B within 10 % of 48 µT
            assert p.gaps_pct < 15 and p.variance_pct < 4.5 and p.wobble_pct < 4 and p.fit_error_pct < 5
            assert abs(p.field_ut - 48.0) <= 4.8
        else:
            assert p.ready_reasons and state_label(v) != "ready: accept it"
            assert state_label(v).startswith("calibrating")
    assert not views[0][1].progress.ready


def test_every_reason_is_a_plain_sentence(tumble_views):
    _, views = tumble_views
    reasons = {r for _, v in views for r in v.progress.reasons + v.progress.ready_reasons}
    # more situations: one axis only, a rejected refit, a field no earth has, too few points, half a sphere
    for raw in (cloud(48.0, n=400), cloud(48.0, n=8000, min_x=0.3), cloud(12.0), np.tile([1.0, 2.0, 3.0], (200, 1))):
        for p in run(MagCalibrator(MagCalParams(expected_field=60.0)), raw):
            reasons.update(p.reasons + p.ready_reasons)
    t = np.arange(3000) / 100.0
    flat = np.column_stack([48 * np.cos(t), 48 * np.sin(t), 0.3 * np.sin(7 * t)]) + 200.0
    for p in run(MagCalibrator(), flat):
        reasons.update(p.reasons)
    cal = MagCalibrator(MagCalParams(max_point_age_s=20.0))
    run(cal, cloud(48.0, n=4000, seed=6))
    for i, m in enumerate(cloud(150.0, n=4000, seed=1, hard_iron=(2000.0, 2000.0, 2000.0))):
        cal.add(m, None, 40.0 + i / 100.0)
        if i % 20 == 19:
            reasons.update(cal.step().reasons)
    assert len(reasons) > 10
    joined = " ".join(reasons)
    for phrase in ("one axis", "not better than the calibration in use", "outside", "Gaps are"):
        assert phrase in joined, phrase
    for r in reasons:
        assert r[0].isupper() and r.endswith("."), r
        for jargon in ("aged", "·B", "valid", "VALID", "FITTING", "COLLECTING", "_pct", "_ut", "None", "nan"):
            assert jargon not in r, (jargon, r)


# --- the pipeline command -------------------------------------------------------------------------------------

class _Board:
    """A device that announces one board and then sends still samples."""

    def __init__(self):
        self.transport = type("T", (), {"info": TransportInfo("test://", "test")})()
        self.taps = []
        self.sent = False

    dialect = "test"

    def poll(self, timeout_s=0.05, max_bytes=65536):
        time.sleep(timeout_s)
        if not self.sent:
            self.sent = True
            return [BoardInfo("test", name="bench", board_id=3)]
        return [Sample(time.monotonic(), accel_g=(0.0, 0.0, 1.0), mag_ut=(0.0, 20.0, -40.0))]

    def write(self, data):
        pass

    def stats(self):
        return {"bytes": 0, "messages": 0, "errors": 0}

    def close(self):
        pass


def test_mag_expected_sets_the_field_by_number_or_place_and_refuses_nonsense(tmp_path):
    opened = []
    pipe = Pipeline(PipelineParams(calibration_dir=str(tmp_path)), opener=lambda url, d: opened.append(_Board()) or opened[-1])
    pipe.start("test://")
    try:
        pipe.post(Command("mag_expected", {"field_ut": 47.5}))
        assert wait_until(lambda: pipe.snapshot().calibration.expected_field is not None, 60)
        snap = pipe.snapshot()
        assert snap.calibration.expected_field.field_ut == 47.5
        assert snap.calibration.progress.expected_field == ExpectedField(47.5)
        pipe.post(Command("mag_expected", {"lat_deg": 80.0, "lon_deg": 0.0, "alt_km": 0.0, "date": "2025-01-01"}))
        assert wait_until(lambda: pipe.snapshot().calibration.expected_field.field_ut != 47.5, 60)
        e = pipe.snapshot().calibration.expected_field
        assert e.field_ut == pytest.approx(55.1785, abs=0.001) and e.inclination_deg == pytest.approx(83.21, abs=0.01)
        pipe.post(Command("mag_expected", {"field_ut": float("nan")}))
        pipe.post(Command("mag_expected", {"lat_deg": 95.0, "lon_deg": 0.0}))
        assert wait_until(lambda: len(pipe.snapshot().notices) >= 2, 60)
        texts = [n.text for n in pipe.snapshot().notices]
        assert texts[-2].startswith("Could not set the expected magnetic field:") and "finite" in texts[-2]
        assert "latitude" in texts[-1]
        assert pipe.snapshot().calibration.expected_field == e, "a refused value leaves the field as it was"
        pipe.post(Command("mag_expected", {}))
        assert wait_until(lambda: pipe.snapshot().calibration.expected_field is None, 60)
        pipe.post(Command("mag_expected", {"field_ut": 50.0}))
        assert wait_until(lambda: pipe.snapshot().calibration.expected_field == ExpectedField(50.0), 60)
        pipe.post(Command("connect", {"url": "test://"}))  # another board, the same desk
        assert wait_until(lambda: len(opened) == 2 and pipe.snapshot().calibration.board_key is not None, 60)
        assert pipe.snapshot().calibration.expected_field == ExpectedField(50.0)
    finally:
        pipe.stop()
