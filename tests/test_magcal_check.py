"""The calibration check (studio/calibration/check.py) and `studio magcal INPUT --check CAL.json`.

Oracles: the simulator's truth (B = 48 µT, dip 65°, the board's hard iron) and closed forms on an even
sphere of points, never the check's own arithmetic.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from studio.calibration import store
from studio.calibration.check import CalibrationCheck, CheckParams, check_calibration
from studio.calibration.magnetic import MagCalibration
from studio.cli import main
from studio.calibration.offline import calibrate_samples
from studio.samples import Sample
from studio.simulator.sensors import SensorModelParams
from tests.magdata import fibonacci_sphere, sim_readings, write_csv

CONTRACT = {"fits", "field_ut", "cal_field_ut", "field_error_pct", "residual_fit_error_pct", "inclination_deg",
            "cal_inclination_deg", "reasons", "points_used", "heading_error_deg", "heading_uncertainty_deg", "can_judge",
            "gaps_pct", "heading_note"}  # the last five: issue 27 (DESIGN.md, third round)
TRUTH = SensorModelParams()
EYE = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _calibrate(t, accel, mag) -> MagCalibration:
    samples = [Sample(t_s=float(t[i]), accel_g=tuple(accel[i]), mag_ut=tuple(mag[i])) for i in range(len(mag))]
    cal = calibrate_samples(samples).calibration
    assert cal is not None
    return cal


@pytest.fixture(scope="module")
def board_cal():
    """A calibration of the simulated tumble board (hard iron (22, −31, 45) µT), from seed 1."""
    return _calibrate(*sim_readings("tumble", 60.0, seed=1))


@pytest.fixture(scope="module")
def phone_cal():
    """A calibration of the simulated phone (|V| ≈ 1000 µT, strong soft iron)."""
    return _calibrate(*sim_readings("phone", 60.0, seed=3))


def test_a_calibration_fits_another_recording_of_its_own_board(board_cal):
    _, accel, mag = sim_readings("tumble", 40.0, seed=7)  # another motion, the same board and place
    c = check_calibration(board_cal, mag, accel)
    assert isinstance(c, CalibrationCheck) and c.fits is True and c.reasons == ()
    assert c.points_used == len(mag)
    assert c.field_ut == pytest.approx(TRUTH.field_ut, rel=0.02)
    assert c.cal_field_ut == board_cal.field_ut
    assert c.field_error_pct < 2.0
    assert c.residual_fit_error_pct < 3.0
    assert c.inclination_deg == pytest.approx(TRUTH.inclination_deg, abs=3.0)
    assert c.cal_inclination_deg == pytest.approx(TRUTH.inclination_deg, abs=3.0)
    assert set(c.to_json()) == CONTRACT


def test_another_boards_calibration_does_not_fit_and_says_so_in_figures(phone_cal):
    """The phone's calibration (V ≈ 1000 µT) on a board with no hard iron: |B| ≈ |invW·V| after calibration."""
    _, accel, mag = sim_readings("clean", 40.0, seed=2)
    c = check_calibration(phone_cal, mag, accel)
    w, v = np.array(phone_cal.soft_iron_inv), np.array(phone_cal.hard_iron_ut)
    centre = float(np.linalg.norm(w @ v))  # where the clean board's sphere lands after the phone's calibration
    assert c.fits is False
    assert abs(c.field_ut - centre) < 1.25 * TRUTH.field_ut
    assert c.field_error_pct > 1000.0
    field_reason = next(r for r in c.reasons if r.startswith("The field after calibration"))
    assert f"{c.field_ut:.0f} µT" in field_reason and f"{phone_cal.field_ut:.1f} µT" in field_reason
    assert "another board or another place" in field_reason
    # off its own sphere by the clean board's whole field: ≈ B/√3 rms of a 48 µT sphere about a far point
    assert c.residual_fit_error_pct > 30.0


def test_a_hard_iron_off_by_d_gives_the_closed_form_figures():
    """Even sphere of radius B about 0, calibration V off by d: |c|² = B² + d² − 2Bd·u with u uniform in −1..1.

    median |c| = √(B² + d²); mean |c| = ((B + d)³ − |B − d|³) / (6Bd); residual = rms(|c| − F)/B.
    """
    b, d = 48.0, 10.0
    pts = fibonacci_sphere(4000) * b
    cal = MagCalibration(4, (d, 0.0, 0.0), EYE, b, 1.0)
    c = check_calibration(cal, pts)
    f = math.sqrt(b * b + d * d)
    mean = ((b + d) ** 3 - abs(b - d) ** 3) / (6 * b * d)
    expect_residual = 100.0 * math.sqrt(2 * f * f - 2 * f * mean) / b
    assert c.field_ut == pytest.approx(f, rel=1e-3)
    assert c.field_error_pct == pytest.approx(100.0 * (f - b) / b, abs=0.01)
    assert c.residual_fit_error_pct == pytest.approx(expect_residual, abs=0.02)  # ≈ 11.96 %
    assert c.fits is False and len(c.reasons) == 1 and "scatter 12.0 %" in c.reasons[0]
    small = check_calibration(MagCalibration(4, (2.0, 0.0, 0.0), EYE, b, 1.0), pts)
    assert small.fits is True and small.residual_fit_error_pct == pytest.approx(100 * 2 / (math.sqrt(3) * b), rel=0.01)


def test_a_changed_dip_is_named(board_cal):
    """The same board where the field dips 40° instead of 65°: only the inclination is off."""
    _, accel, mag = sim_readings("tumble", 40.0, seed=5, inclination_deg=40.0)
    c = check_calibration(board_cal, mag, accel)
    assert c.fits is False
    assert c.inclination_deg == pytest.approx(40.0, abs=3.0)
    assert c.field_error_pct < 2.0 and c.residual_fit_error_pct < 3.0
    (reason,) = c.reasons
    assert reason.startswith(f"The field dips {c.inclination_deg:.1f}° after calibration, but "
                             f"{board_cal.inclination_deg:.1f}° when this calibration was made")


def test_without_an_accelerometer_or_a_calibration_inclination_the_dip_is_not_compared(board_cal):
    _, accel, mag = sim_readings("tumble", 20.0, seed=5, inclination_deg=40.0)
    no_accel = check_calibration(board_cal, mag)
    assert no_accel.inclination_deg is None and no_accel.fits is True
    no_cal_dip = MagCalibration(board_cal.model, board_cal.hard_iron_ut, board_cal.soft_iron_inv, board_cal.field_ut,
                                board_cal.fit_error_pct)
    c = check_calibration(no_cal_dip, mag, accel)
    assert c.cal_inclination_deg is None and c.inclination_deg == pytest.approx(40.0, abs=3.0) and c.fits is True
    assert check_calibration(board_cal, mag, accel[:10]).inclination_deg is None  # rows that do not pair up


def test_too_few_points_and_nan_only_input():
    pts = fibonacci_sphere(200) * 48.0
    cal = MagCalibration(4, (0.0, 0.0, 0.0), EYE, 48.0, 1.0)
    few = check_calibration(cal, pts[:12])
    assert few.fits is False and few.points_used == 12
    assert few.reasons == ("Only 12 readings: at least 50 are needed to check a calibration.",)
    assert check_calibration(cal, pts[:50]).fits is True  # the minimum itself is enough
    assert check_calibration(cal, pts[:49], params=CheckParams(min_points=49)).fits is True
    nan = check_calibration(cal, np.full((300, 3), np.nan))
    assert nan.fits is False and nan.points_used == 0 and nan.field_ut is None and nan.residual_fit_error_pct is None
    assert nan.reasons == ("No usable magnetometer readings: at least 50 are needed to check a calibration.",)
    json.dumps(nan.to_json(), allow_nan=False)


def test_nan_rows_and_spikes_are_left_out():
    pts = fibonacci_sphere(500) * 48.0 + np.array([5.0, -3.0, 2.0])
    cal = MagCalibration(4, (5.0, -3.0, 2.0), EYE, 48.0, 1.0)
    dirty = np.vstack([pts, np.full((100, 3), np.nan), [[1e9, 0.0, 0.0]] * 5, [[np.inf, 1.0, 1.0]]])
    c = check_calibration(cal, dirty)
    assert c.points_used == 500 and c.fits is True
    assert c.field_ut == pytest.approx(48.0, abs=1e-6) and c.residual_fit_error_pct < 1e-6


def test_a_calibration_with_values_that_are_not_numbers_is_a_reason_not_an_exception():
    bad = MagCalibration(4, (math.nan, 0.0, 0.0), EYE, 48.0, 1.0)
    c = check_calibration(bad, fibonacci_sphere(100) * 48.0)
    assert c.fits is False and c.reasons and c.points_used == 0
    zero = check_calibration(MagCalibration(4, (0.0, 0.0, 0.0), EYE, 0.0, 1.0), fibonacci_sphere(100) * 48.0)
    assert zero.fits is False and zero.field_error_pct is None and "0.0 µT" in zero.reasons[0]


def test_it_is_cheap_enough_to_run_every_second():
    rng = np.random.default_rng(0)
    mag = fibonacci_sphere(800) * 48.0 + rng.normal(0, 0.5, (800, 3))
    accel = rng.normal(0, 1, (800, 3))
    cal = MagCalibration(10, (0.0, 0.0, 0.0), EYE, 48.0, 1.0, inclination_deg=60.0)
    check_calibration(cal, mag, accel)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        check_calibration(cal, mag, accel)
        times.append(time.perf_counter() - t0)
    assert sorted(times)[2] < 0.05  # the median of five; about 1 ms on an idle core


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)
arrays = hnp.arrays(np.float64, st.tuples(st.integers(0, 120), st.just(3)), elements=finite_or_not)
odd_shapes = hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=5), elements=finite_or_not)
numbers = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mag=st.one_of(arrays, odd_shapes), accel=st.one_of(st.none(), arrays, odd_shapes),
       v=st.tuples(numbers, numbers, numbers), w=st.lists(numbers, min_size=9, max_size=9),
       field=st.one_of(numbers, st.just(math.nan)), incl=st.one_of(st.none(), st.floats(-90, 90)))
def test_the_check_never_raises_and_always_gives_valid_json(mag, accel, v, w, field, incl):
    cal = MagCalibration(10, v, (tuple(w[0:3]), tuple(w[3:6]), tuple(w[6:9])), field, 1.0, inclination_deg=incl)
    c = check_calibration(cal, mag, accel)
    assert isinstance(c.fits, bool) and isinstance(c.reasons, tuple)
    assert all(isinstance(r, str) and r for r in c.reasons)
    assert c.fits == (not c.reasons)
    if c.fits:
        assert c.points_used >= CheckParams().min_points
    json.dumps(c.to_json(), allow_nan=False)


# --- the CLI ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("check")
    board = write_csv(d / "board.csv", *sim_readings("tumble", 60.0, seed=1))
    # 60 s: enough of the sphere for `--check` to judge the heading error (issue 27); 30 s (seed 9) left 59 %
    # of it empty, and the check now says it cannot judge rather than "fits"
    again = write_csv(d / "again.csv", *sim_readings("tumble", 60.0, seed=5))
    phone = write_csv(d / "phone.csv", *sim_readings("phone", 60.0, seed=3))
    return d, board, again, phone


def _json_of(capsys, *argv):
    code = main([*map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_check_against_a_magcal_json_result(inputs, capsys):
    d, board, again, phone = inputs
    code, out, _ = _json_of(capsys, "magcal", board, "--json")
    assert code == 0
    cal_json = d / "cal.json"
    cal_json.write_text(out, encoding="utf-8")
    code, out, err = _json_of(capsys, "magcal", again, "--check", cal_json, "--json")
    obj = json.loads(out)
    assert code == 0 and set(obj) == CONTRACT and obj["fits"] is True and obj["reasons"] == []
    assert obj["cal_field_ut"] == json.loads(cal_json.read_text())["field_ut"]
    # the --json result carries the inclination since issue 27 (it had none before)
    assert obj["cal_inclination_deg"] == pytest.approx(TRUTH.inclination_deg, abs=3.0)
    assert obj["inclination_deg"] == pytest.approx(TRUTH.inclination_deg, abs=3.0)
    assert obj["points_used"] == 6000  # every reading of again.csv
    code, out, _ = _json_of(capsys, "magcal", phone, "--check", cal_json, "--json")
    obj = json.loads(out)
    assert code == 0 and obj["fits"] is False and obj["field_error_pct"] > 1000
    assert any(f"{obj['field_ut']:.0f} µT" in r for r in obj["reasons"])


def test_check_against_a_boards_stored_file_and_the_summary(inputs, capsys, tmp_path, monkeypatch):
    d, board, again, phone = inputs
    monkeypatch.setenv("STUDIO_CAL_DIR", str(tmp_path))
    assert main(["magcal", str(board), "--save", "bench-7"]) == 0
    capsys.readouterr()
    stored = store.board_file("bench-7")
    code, out, _ = _json_of(capsys, "magcal", again, "--check", stored, "--json")
    obj = json.loads(out)
    assert code == 0 and obj["fits"] is True
    assert obj["cal_inclination_deg"] == pytest.approx(TRUTH.inclination_deg, abs=3.0)  # the store keeps it
    code, out, _ = _json_of(capsys, "magcal", phone, "--check", stored)
    assert code == 0 and "DOES NOT FIT" in out and "The field after calibration is" in out


@pytest.mark.parametrize("content", [None, "{not json", "[1, 2, 3]", '{"format": "sensor-fusion-studio calibration",'
                                     ' "sections": {"accel": {"current": {}}}}', '{"model": 10}'])
def test_an_unreadable_calibration_file_is_one_line_and_exit_2(inputs, capsys, tmp_path, content):
    _, board, _, _ = inputs
    path = tmp_path / "cal.json"
    if content is not None:
        path.write_text(content, encoding="utf-8")
    code, out, err = _json_of(capsys, "magcal", board, "--check", path, "--json")
    assert code == 2 and out == "" and err.startswith("studio: error:") and err.count("\n") == 1
    assert str(path) in err


def test_an_unreadable_input_is_exit_2_and_check_combined_with_a_fit_is_refused(inputs, capsys, tmp_path):
    d, board, _, _ = inputs
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(MagCalibration(4, (0.0, 0.0, 0.0), EYE, 48.0, 1.0).to_json()), encoding="utf-8")
    code, _, err = _json_of(capsys, "magcal", tmp_path / "missing.csv", "--check", cal)
    assert code == 2 and err.count("\n") == 1
    code, _, err = _json_of(capsys, "magcal", board, "--check", cal, "--export", "fusion")
    assert code == 2 and "--check" in err and err.count("\n") == 1


def test_the_page_history_turns_red_when_the_hard_iron_jumped():
    """web.magcal_view.history_html shows the change of V in red above the drift limit, grey below."""
    from studio.calibration.history import SavedCalibration, previous_change
    from studio.calibration.magnetic import MagCalibration
    from web.magcal_view import history_html

    def saved(v, when):
        return SavedCalibration(when, MagCalibration(model=10, hard_iron_ut=v, field_ut=48.0, fit_error_pct=2.0,
                                                     gaps_pct=5.0, variance_pct=1.0, wobble_pct=1.0, points_used=400))

    history = [saved((10.0, 0.0, 0.0), "2026-12-01T10:00:00Z"), saved((10.0, 12.0, 0.0), "2026-12-02T10:00:00Z")]
    change = previous_change(history)
    assert change is not None and abs(change.step_ut - 12.0) < 1e-9 and change.warning
    page = history_html([h.to_json() for h in history], None, change)
    assert "#c92a2a" in page and "V moved 12.0 µT" in page
    small = previous_change([history[0], saved((10.0, 1.0, 0.0), "2026-12-02T10:00:00Z")])
    assert not small.warning
    assert "#c92a2a" not in history_html([history[0].to_json()], None, small)
