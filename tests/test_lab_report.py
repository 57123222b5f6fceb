"""The report a lab files (issue 27, item 8): an Allan table (τ, σ, bounds, EDF, noise type), the test
conditions (temperature when present), the accelerometer fit's leave-one-out residual beside its
in-sample one; the lot report's A4 print is in test_report_browser.py."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from studio.calibration.accel import calibrate_poses
from studio.cli import main
from studio.samples import Sample
from studio.sources import write_csv_samples
from tests.test_accelcal_cli import robot_csv  # noqa: F401  (a fixture)


def _still_csv(path: Path, seconds: float = 40.0, temperature: bool = True) -> Path:
    rng = np.random.default_rng(4)
    t = np.arange(int(seconds * 100)) / 100.0
    gyro = rng.normal(0.0, 0.05, (len(t), 3)) + [0.2, -0.1, 0.05]
    accel = rng.normal(0.0, 0.001, (len(t), 3)) + [0.0, 0.0, 1.0]
    temp = 24.0 + 0.5 * t / seconds  # warming by half a degree over the record
    samples = [Sample(t_s=float(ti), accel_g=tuple(a), gyro_dps=tuple(g),
                      temperature_c=float(tc) if temperature else None)
               for ti, a, g, tc in zip(t, accel, gyro, temp)]
    with open(path, "w", newline="") as f:
        write_csv_samples(samples, f)
    return path


def test_the_report_has_the_allan_table_and_the_test_conditions(tmp_path, capsys):
    csv = _still_csv(tmp_path / "still.csv")
    out = tmp_path / "r.html"
    assert main(["report", str(csv), "-o", str(out), "--no-plots"]) == 0
    page = out.read_text(encoding="utf-8")
    assert "<h2>Test conditions</h2>" in page and "24.25 °C (from 24 to 24.5 °C over the span)" in page
    assert "<h2>Allan deviation</h2>" in page and "EDF" in page and "white (random walk)" in page
    table = page[page.index('<table class="allan">'):]
    table = table[:table.index("</table>")]
    assert table.count("<tr>") >= 15  # a row per τ (ten per decade up to a tenth of 40 s)
    assert "noise density band (Hz)" in page
    capsys.readouterr()
    assert main(["noise", str(csv), "--json", "--curves"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["timing"]["conditions"]["temperature_c"] == pytest.approx({"mean": 24.25, "min": 24.0, "max": 24.5}, abs=0.01)
    edf = obj["gyro"]["allan"]["edf"]
    assert len(edf) == 3 and len(edf[0]) == len(obj["gyro"]["allan"]["taus_s"])
    assert all(e is None or e > 0 for e in edf[0]) and edf[0][0] > edf[0][-1]  # fewer degrees at long τ


def test_without_a_temperature_the_report_says_so(tmp_path):
    csv = _still_csv(tmp_path / "cold.csv", 20.0, temperature=False)
    out = tmp_path / "r.html"
    assert main(["report", str(csv), "-o", str(out), "--no-plots"]) == 0
    assert "not recorded (the board sent no temperature)" in out.read_text(encoding="utf-8")


def test_leave_one_out_residual_beside_the_in_sample_one():
    # Poses with a known 2 mg error each: the in-sample rms flatters (nine parameters soak up part of
    # it), the leave-one-out rms does not. For a least-squares fit of p parameters to n points, the
    # in-sample residual is about σ·√((n − p)/n) and the leave-one-out one about σ·√(n/(n − p)).
    rng = np.random.default_rng(11)
    dirs = rng.normal(size=(14, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    sigma_g = 0.002
    true_inv = np.array([[1.02, 0.01, 0.0], [0.01, 0.98, -0.01], [0.0, -0.01, 1.01]])
    offset = np.array([0.02, -0.01, 0.015])
    raw = (np.linalg.inv(true_inv) @ (dirs * (1.0 + rng.normal(0, sigma_g, (14, 1)))).T).T + offset
    fit = calibrate_poses(raw)
    assert fit.accepted and fit.model == 10
    n, p = 14, 9
    assert fit.residual_mg < 2.0 < fit.residual_loo_mg
    assert fit.residual_loo_mg / fit.residual_mg == pytest.approx(n / (n - p), rel=0.5)


def test_the_accelcal_summary_and_the_report_carry_both_residuals(robot_csv, capsys):
    from studio.analysis.report import accel_text

    path, _ = robot_csv
    assert main(["accelcal", str(path)]) == 0
    out = capsys.readouterr().out
    (line,) = [ln for ln in out.splitlines() if "leave-one-out:" in ln]
    assert float(line.split()[1]) > 0
    assert accel_text({"model": 10, "residual_mg": 0.12, "residual_loo_mg": 0.2}) == (
        "in use (10-element), fit residual 0.12 mg rms in-sample, 0.2 mg leave-one-out")
    assert "not recorded" in accel_text({"model": 7})
