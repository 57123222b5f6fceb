"""`studio magcal --check` answers "how wrong would my heading be" on real sweeps (issue 27 items 1 and 5).

Data (tests/data/README.md): a real phone (LG Nexus 5, raw magnetometer, |V| ≈ 420 µT) held in front of a
walker (tyrex, Jakob NoDist AR), and a real IMU turned through every orientation (BROAD trial 21).

Oracle: the tilt-compensated eCompass heading of Freescale AN4248 (Ozyagcilar, "Implementing a
Tilt-Compensated eCompass using Accelerometer and Magnetometer Sensors", eqs. 13, 15, 22), computed with
the true and with the wrong calibration, independently of the check's own vector formula:
    φ = atan2(Gy, Gz), θ = atan(−Gx / (Gy sin φ + Gz cos φ)),
    ψ = atan2(Bz sin φ − By cos φ, Bx cos θ + By sin θ sin φ + Bz sin θ cos φ).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from studio.calibration.check import SWEEP_CHECK_PARAMS, check_calibration
from studio.calibration.magnetic import MagCalibration, fit_robust
from studio.calibration.offline import calibrate_samples, file_calibration
from studio.cli import main
from studio.sample_input import load_samples_needing

DATA = Path(__file__).parent / "data"
PHONE = DATA / "tyrex_jakob_ar_mag.csv"
SWEEP = DATA / "broad21_sweep.csv"


def _arrays(path):
    x = np.loadtxt(path, delimiter=",", skiprows=1)
    return x[:, 4:7], x[:, 1:4]


def _an4248_heading_deg(cal: MagCalibration, mag, accel) -> np.ndarray:
    b = cal.apply_array(mag)
    gx, gy, gz = accel.T
    phi = np.arctan2(gy, gz)
    theta = np.arctan(-gx / (gy * np.sin(phi) + gz * np.cos(phi)))
    bx, by, bz = b.T
    return np.degrees(np.arctan2(bz * np.sin(phi) - by * np.cos(phi),
                                 bx * np.cos(theta) + by * np.sin(theta) * np.sin(phi) + bz * np.sin(theta) * np.cos(phi)))


def _oracle_p95_deg(true: MagCalibration, wrong: MagCalibration, mag, accel) -> float:
    rest = np.abs(np.linalg.norm(accel, axis=1) - 1.0) < 0.1
    d = _an4248_heading_deg(wrong, mag[rest], accel[rest]) - _an4248_heading_deg(true, mag[rest], accel[rest])
    return float(np.percentile(np.abs((d + 180.0) % 360.0 - 180.0), 95.0))


def _perturbed(cal: MagCalibration, dv=(0.0, 0.0, 0.0), rot: Rotation | None = None) -> MagCalibration:
    w = np.array(cal.soft_iron_inv)
    if rot is not None:
        w = rot.as_matrix() @ w
    return MagCalibration(cal.model, tuple(np.array(cal.hard_iron_ut) + dv), tuple(map(tuple, w)), cal.field_ut,
                          cal.fit_error_pct)  # like a --json result before issue 27: no inclination


def _wrong_ones(cal: MagCalibration):
    """Hard iron off by 3 and 5 µT (two directions each) and the soft iron rotated by 5° and 10°."""
    rng = np.random.default_rng(27)
    out = []
    for d in (3.0, 5.0):
        u = rng.normal(size=3)
        out.append((f"V off {d:g} µT", _perturbed(cal, d * u / np.linalg.norm(u))))
    for deg, axis in ((5.0, (0, 0, 1)), (10.0, (1, 0, 0))):
        out.append((f"invW rotated {deg:g}°", _perturbed(cal, rot=Rotation.from_rotvec(np.radians(deg) * np.array(axis)))))
    return out


@pytest.fixture(scope="module", params=["sweep", "phone"])
def recording(request):
    path = SWEEP if request.param == "sweep" else PHONE
    samples = load_samples_needing(str(path), ("mag_ut",))
    true = file_calibration(calibrate_samples(samples), samples)  # what `studio magcal --json` gives
    assert true is not None
    return request.param, path, true, *_arrays(path)


def test_a_wrong_calibration_is_flagged_with_its_heading_error(recording):
    name, _, true, mag, accel = recording
    own = check_calibration(true, mag, accel, SWEEP_CHECK_PARAMS)
    for label, wrong in _wrong_ones(true):
        c = check_calibration(wrong, mag, accel, SWEEP_CHECK_PARAMS)
        oracle = _oracle_p95_deg(true, wrong, mag, accel)
        assert oracle > 2.0, label  # the premise: each of these is a real heading error
        assert c.fits is False and c.can_judge is True, (name, label, c.heading_error_deg, c.heading_uncertainty_deg)
        assert any(r.startswith("With this calibration headings would be off by up to") for r in c.reasons), label
        # the estimate is against a fresh fit, not the truth: it agrees with the oracle within the fresh fit's
        # uncertainty plus how far the true calibration itself is from that fit
        assert abs(c.heading_error_deg - oracle) <= c.heading_uncertainty_deg + own.heading_error_deg + 0.5, label


def _least_squares_fits(mag) -> list[MagCalibration]:
    """The plain 4-, 7- and 10-element fits of every reading: the best calibrations these readings allow."""
    out = []
    for model in (4, 7, 10):
        fit, _ = fit_robust(mag, model)
        out.append(MagCalibration(model, fit.hard_iron_ut, fit.soft_iron_inv, fit.field_ut, fit.fit_error_pct))
    return out


def test_the_true_calibration_passes_where_the_sweep_can_judge_it_and_is_not_called_fitting_where_not(recording):
    name, _, true, mag, accel = recording
    c = check_calibration(true, mag, accel, SWEEP_CHECK_PARAMS)
    assert c.heading_error_deg is not None and c.heading_uncertainty_deg is not None
    assert c.heading_error_deg < 2.0  # the studio's own result from these readings is never called wrong
    assert not any(r.startswith("With this calibration headings would be off") for r in c.reasons)
    if name == "sweep":  # every orientation: the fresh fit pins the heading to < 1°
        for best in _least_squares_fits(mag):
            b = check_calibration(best, mag, accel, SWEEP_CHECK_PARAMS)
            assert b.fits is True and b.can_judge is True and b.reasons == (), best.model
            assert b.heading_error_deg + b.heading_uncertainty_deg <= 2.0 and b.gaps_pct < 15.0
    else:  # a walk with the phone held up: ~40 % of the sphere empty, the heading known to ±2–3° only
        assert c.can_judge is False and c.fits is False
        assert c.heading_error_deg < 2.0 < c.heading_error_deg + c.heading_uncertainty_deg
        (reason,) = c.reasons
        assert reason.startswith("These readings cannot judge the calibration's heading error.")


def test_too_little_coverage_says_so_rather_than_fits():
    """The first 10 s of the sweep: the calibration from the whole sweep is not called fitting."""
    mag, accel = _arrays(SWEEP)
    samples = load_samples_needing(str(SWEEP), ("mag_ut",))
    true = file_calibration(calibrate_samples(samples), samples)
    n = int(np.searchsorted(np.loadtxt(SWEEP, delimiter=",", skiprows=1, usecols=0), 10.0))
    c = check_calibration(true, mag[:n], accel[:n], SWEEP_CHECK_PARAMS)
    assert c.fits is False and c.can_judge is False
    assert any("cannot judge" in r for r in c.reasons)


def test_the_cli_check_and_the_json_result_carry_heading_error_and_inclination(tmp_path, capsys):
    assert main(["magcal", str(SWEEP), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["inclination_deg"] == pytest.approx(69.3, abs=3.0)  # BROAD's lab: dip ≈ 69°
    assert result["ready"] is True and result["ready_reasons"] == []
    wrong = {**result, "hard_iron_ut": [v + d for v, d in zip(result["hard_iron_ut"], (3.0, 0.0, 0.0))]}
    (tmp_path / "wrong.json").write_text(json.dumps(wrong), encoding="utf-8")
    assert main(["magcal", str(SWEEP), "--check", str(tmp_path / "wrong.json"), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["fits"] is False and obj["can_judge"] is True and obj["heading_error_deg"] > 2.0
    assert obj["cal_inclination_deg"] == pytest.approx(result["inclination_deg"])
    assert main(["magcal", str(SWEEP), "--check", str(tmp_path / "wrong.json")]) == 0
    out = capsys.readouterr().out
    assert "DOES NOT FIT" in out and "heading error" in out and f"{obj['heading_error_deg']:.1f}°" in out


def test_the_first_seconds_of_a_sweep_are_flagged_not_ready_by_the_pages_rule(tmp_path, capsys, monkeypatch):
    """Item 5: 5 s of the sweep (143 readings at 28.6 Hz) give an accepted fit with 61 % of the sphere empty."""
    rows = (DATA / "broad21_sweep.csv").read_text(encoding="utf-8").splitlines()
    t = np.array([float(r.split(",")[0]) for r in rows[1:]])
    keep = [rows[0]] + [r for r, ts in zip(rows[1:], t) if 60.0 <= ts < 65.0]
    short = tmp_path / "first5s.csv"
    short.write_text("\n".join(keep) + "\n", encoding="utf-8")
    samples = load_samples_needing(str(short), ("mag_ut",))
    cal = calibrate_samples(samples)
    assert cal.calibration is not None and cal.progress.ready is False  # the page's own rule says not ready
    assert main(["magcal", str(short), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["accepted"] is True and obj["ready"] is False
    assert obj["ready_reasons"] and obj["ready_reasons"][0].startswith("Gaps are")
    monkeypatch.setenv("STUDIO_CAL_DIR", str(tmp_path / "store"))
    assert main(["magcal", str(short), "--export", "ardupilot", "--save", "b1"]) == 0
    captured = capsys.readouterr()
    assert captured.out.splitlines()[1].startswith("# NOT READY")  # right under the file's title line
    assert "NOT READY" in captured.err and captured.err.count("warning:") >= 2  # the export and the save
    assert main(["magcal", str(short)]) == 0
    assert "NOT READY" in capsys.readouterr().out


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)
rows = hnp.arrays(np.float64, st.tuples(st.integers(0, 200), st.just(3)), elements=finite_or_not)
numbers = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mag=rows, accel=st.one_of(st.none(), rows), v=st.tuples(numbers, numbers, numbers),
       w=st.lists(numbers, min_size=9, max_size=9), sphere=st.booleans())
def test_the_sweep_check_never_raises_and_always_gives_valid_json(mag, accel, v, w, sphere):
    if sphere:  # a real sphere with accelerometer rows near 1 g, so the estimate runs to the end
        rng = np.random.default_rng(len(mag))
        d = rng.normal(size=(200, 3))
        mag = 48.0 * d / np.linalg.norm(d, axis=1, keepdims=True) + rng.normal(0, 0.3, (200, 3))
        accel = d / np.linalg.norm(d, axis=1, keepdims=True)
    cal = MagCalibration(10, v, (tuple(w[0:3]), tuple(w[3:6]), tuple(w[6:9])), 48.0, 1.0)
    c = check_calibration(cal, mag, accel, SWEEP_CHECK_PARAMS)
    assert c.fits == (not c.reasons) and isinstance(c.can_judge, bool)
    if c.fits:
        assert c.can_judge or c.heading_note
    json.dumps(c.to_json(), allow_nan=False)
