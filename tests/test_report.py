"""The single-session report a lab files: provenance, calibration, datasheet margins, plots of any length."""

from __future__ import annotations

import base64
import html
import math
import re
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import periodogram

from studio.analysis.datasheets import PARTS, Check, compare
from studio.analysis.noise import psd_welch
from studio.analysis.provenance import read_provenance
from studio.calibration.magnetic import MagCalibration
from studio.cli import main
from studio.device import Device
from studio.pipeline import Command, Pipeline, PipelineParams
from studio.samples import Sample
from studio.simulator import BoardParams, SimBoard
from studio.sources import write_csv_samples
from test_noise_cli import write_recording
from waiting import wait_until

NOTE = "bench 3 <script>alert('x')</script> & lid open"
MARKER = "tapped <b>the</b> board"


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def page_text(page: str) -> str:
    """The page without its images (base64 could hold any letters)."""
    return re.sub(r'src="data:image/png;base64,[A-Za-z0-9+/=]+"', 'src=""', page)


@pytest.fixture(scope="module")
def page_recording(tmp_path_factory) -> Path:
    """A recording made by the page's own recorder (the pipeline) on a simulated still board, at ten times
    real time: a note, then a marker half-way."""
    folder = tmp_path_factory.mktemp("page")
    pipe = Pipeline(PipelineParams(recordings_dir=str(folder), calibration_dir=str(folder / "cal")),
                    opener=lambda url, d: Device.open(url, d))
    pipe.start("sim://?profile=still&seed=4&speed=10")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total > 5, 60)
        pipe.post(Command("record_start", {"name": "bench", "note": NOTE}))
        assert wait_until(lambda: pipe.snapshot().recording is not None, 60)
        time.sleep(0.25)
        pipe.post(Command("record_mark", {"text": MARKER}))
        time.sleep(0.25)
        pipe.post(Command("record_stop"))
        assert wait_until(lambda: pipe.snapshot().recording is None, 60)
    finally:
        pipe.stop()
    return folder / "bench.sfr"


def test_the_page_says_where_the_session_came_from(page_recording, tmp_path, capsys):
    out_path = tmp_path / "report.html"
    code, _, _ = run_cli(capsys, "report", str(page_recording), "-o", str(out_path), "--no-plots")
    assert code == 0
    page = out_path.read_text(encoding="utf-8")
    prov = read_provenance(page_recording)
    assert prov.host == socket.gethostname()  # the writer records it from now on
    for text in ("sim://?profile=still&seed=4&speed=10", "native", "SimBoard", "studio-sim 1.0",
                 socket.gethostname(), prov.started_utc.replace("T", " ").replace("Z", " UTC")):
        assert html.escape(text) in page, text
    assert f"id {prov.board_id}" in page and prov.board_id is not None
    # notes and markers are text, never markup
    assert html.escape(NOTE) in page and "<script" not in page and "<b>the" not in page
    assert html.escape(MARKER) in page
    (marker,) = [m for m in prov.markers if m.kind == "marker"]
    assert 0.1 < marker.at_s < 5.0 and f"<td>{marker.at_s:.4g}</td>" in page
    assert "closed cleanly" in page and "No magnetic calibration was in use" in page


def test_noise_plot_html_writes_the_same_filed_page(page_recording, tmp_path, capsys):
    """`studio noise --plot OUT.html` gives the report's page, provenance included, not a bare one."""
    out_path = tmp_path / "noise.html"
    code, _, _ = run_cli(capsys, "noise", str(page_recording), "--plot", str(out_path))
    assert code == 0
    page = out_path.read_text(encoding="utf-8")
    for text in ("sim://?profile=still&seed=4&speed=10", socket.gethostname(), MARKER):
        assert html.escape(text) in page, text
    assert "<script" not in page


def test_an_older_recording_says_not_recorded_and_a_csv_says_unknown(tmp_path, capsys):
    old = tmp_path / "old.sfr"
    write_recording(old, 12.0, header={"host": None})  # as written before the host was recorded
    code, _, _ = run_cli(capsys, "report", str(old), "-o", str(tmp_path / "old.html"), "--no-plots")
    page = (tmp_path / "old.html").read_text(encoding="utf-8")
    assert code == 0 and '<td class="k">host</td><td class="k"><span class="na">not recorded</span>' in page
    assert "No notes were written" in page and "No markers" in page

    board = SimBoard(BoardParams(profile="still", seed=2, rate_hz=50.0))
    samples = [Sample(t_s=r.t_us * 1e-6, gyro_dps=r.gyro_dps) for r in board.readings(600)]
    csv = tmp_path / "still.csv"
    with open(csv, "w", newline="") as f:
        write_csv_samples(samples, f)
    code, _, _ = run_cli(capsys, "report", str(csv), "-o", str(tmp_path / "csv.html"), "--no-plots")
    page = (tmp_path / "csv.html").read_text(encoding="utf-8")
    assert code == 0 and "A studio CSV carries no metadata" in page and "still.csv" in page
    assert "12.0 s" in page  # 600 readings at 50 Hz: 11.98 s from the first to the last
    assert '<td class="k">host</td><td class="k"><span class="na">unknown</span>' in page
    assert "does not record which calibration was in use" in page


def _field_of(path: Path) -> np.ndarray:
    from studio.sources import load_samples

    return np.mean([s.mag_ut for s in load_samples(path) if s.mag_ut is not None], axis=0)


@pytest.mark.parametrize("scale, verdict", [(1.0, "Cannot judge fully"), (2.0, "Does not fit this session")])
def test_the_calibration_in_use_is_checked_on_the_session(tmp_path, capsys, scale, verdict):
    probe = tmp_path / "probe.sfr"
    write_recording(probe, 12.0, seed=3)
    field = float(np.linalg.norm(_field_of(probe)))
    cal = MagCalibration(model=4, field_ut=field * scale, fit_error_pct=1.5).to_json()
    path = tmp_path / "cal.sfr"
    write_recording(path, 12.0, seed=3, header={"calibration": {"magnetic": cal, "accel": None, "gyro": None}})
    code, _, _ = run_cli(capsys, "report", str(path), "-o", str(tmp_path / "r.html"), "--no-plots")
    page = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert code == 0 and "<h2>Calibration</h2>" in page and verdict in page
    assert f"B = {field * scale:.4g} µT" in page
    if scale == 1.0:  # a still board shows one direction: the field agrees, the shape cannot be judged
        assert "the board lay still" in page and "Fits this session" not in page
    else:
        assert "(50 % off" in page  # |F − 2F| / 2F


def test_a_mag_noise_of_101_4_fails_a_limit_of_100_by_default():
    (mag,) = [f for f in PARTS["fxos8700"] if f.key == "mag.noise_density_nt_rthz"]
    (check,) = compare({"mag": {"noise_density_nt_rthz": [99.0, 101.4, -100.2]}}, [mag])
    assert mag.value == 100.0
    assert check.passed is False and check.tolerance_pct == 0.0
    assert check.worst == 101.4
    assert check.margin == pytest.approx(100.0 - 101.4)
    assert check.margin_pct == pytest.approx(100.0 * (100.0 - 101.4) / 100.0)
    (lenient,) = compare({"mag": {"noise_density_nt_rthz": [99.0, 101.4, -100.2]}}, [mag], tolerance_pct=1.5)
    assert lenient.passed is True  # 101.4 ≤ 100 × 1.015
    (exact,) = compare({"mag": {"noise_density_nt_rthz": [100.0, 100.0, 100.0]}}, [mag])
    assert exact.passed is True and exact.margin == 0.0


def test_the_verdict_table_shows_limit_margin_and_tolerance(tmp_path, capsys):
    path = tmp_path / "still.sfr"
    write_recording(path, 12.0, seed=8)
    code, out, _ = run_cli(capsys, "noise", str(path), "--json")
    worst = max(abs(v) for v in __import__("json").loads(out)["gyro"]["noise_density_mdps_rthz"])
    limit = round(worst / 1.014, 3)  # the worst axis 1.4 % over the limit, as 101.4 against 100
    code, out, _ = run_cli(capsys, "noise", str(path), "--datasheet", f"gyro.noise_density_mdps_rthz={limit}")
    (line,) = [ln for ln in out.splitlines() if "[gyro.noise_density_mdps_rthz]" in ln]
    # issue 27, item 3: 1.4 % over is within the 12 s record's uncertainty, so the call is not FAIL
    # but inconclusive, with the record length that would decide it on the next line
    assert code == 0 and line.split()[0] == "inconclusive"
    assert "gyroscope noise density (mdps/√Hz)" in line and f"limit {limit:.4g}" in line
    assert f"margin {limit - worst:.4g} ({100 * (limit - worst) / limit:+.1f} %)" in line
    assert "tolerance 0 %" in line and "datasheet (tolerance 0 %" in out
    decide = out.splitlines()[out.splitlines().index(line) + 1]
    assert "would decide it" in decide and "this one: 12" in decide
    over = round(worst / 1.3, 3)  # 30 % over: far outside the interval, a FAIL
    code, out, _ = run_cli(capsys, "noise", str(path), "--datasheet", f"gyro.noise_density_mdps_rthz={over}")
    (line,) = [ln for ln in out.splitlines() if "[gyro.noise_density_mdps_rthz]" in ln]
    assert code == 0 and line.split()[0] == "FAIL"

    out_path = tmp_path / "r.html"
    code, _, _ = run_cli(capsys, "report", str(path), "-o", str(out_path), "--no-plots", "--tolerance-pct", "2",
                         "--datasheet", f"gyro.noise_density_mdps_rthz={limit}")
    page = out_path.read_text(encoding="utf-8")
    assert "Tolerance used: <b>2 %</b>" in page and "<td>2 %</td>" in page
    # 0.6 % under the tolerated limit, inside the interval: inconclusive, and the page says for how long
    assert f"<td>{limit - worst:.4g}</td>" in page and '<span class="inc">inconclusive (needs a longer record)' in page
    assert "would decide it" in page
    code, _, _ = run_cli(capsys, "report", str(path), "-o", str(out_path), "--no-plots", "--tolerance-pct", "20",
                         "--datasheet", f"gyro.noise_density_mdps_rthz={limit}", "--force")
    page = out_path.read_text(encoding="utf-8")
    assert "Tolerance used: <b>20 %</b>" in page and '<span class="pass">PASS</span>' in page


def test_the_tolerance_defaults_to_zero_everywhere():
    import argparse

    from studio.analysis.session import BoardEvaluation, evaluate
    from studio.commands.noise import add_evaluation_arguments

    parser = argparse.ArgumentParser()
    add_evaluation_arguments(parser)
    assert parser.parse_args([]).tolerance_pct == 0.0
    assert evaluate.__defaults__[1] == 0.0 and BoardEvaluation.__dataclass_fields__["tolerance_pct"].default == 0.0
    assert compare.__defaults__ == (0.0,)
    assert Check("a.b", 1.0, (None,), None, "user", "", 0.0).margin is None


@pytest.mark.parametrize("seconds", [0.2, 1.0, 3.5, 10.0])
def test_recordings_of_any_length_draw_every_plot(tmp_path, capsys, seconds):
    path = tmp_path / f"still_{seconds}.sfr"
    write_recording(path, seconds)
    out_path = tmp_path / "r.html"
    code, _, err = run_cli(capsys, "report", str(path), "-o", str(out_path))
    assert code == 0, err
    page = out_path.read_text(encoding="utf-8")
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(images) == 4 and all(base64.b64decode(i)[:4] == b"\x89PNG" for i in images)
    assert "could not be drawn" not in page
    if seconds == 3.5:  # the length the issue's `--plot` crashed on
        png = tmp_path / "n.png"
        code, _, err = run_cli(capsys, "noise", str(path), "--plot", str(png))
        assert code == 0 and png.read_bytes()[:4] == b"\x89PNG", err


def test_a_sensor_too_short_to_plot_is_explained(tmp_path, capsys):
    rng = np.random.default_rng(1)
    rows = ["t_s,gyro_x_dps,gyro_y_dps,gyro_z_dps,mag_x_ut,mag_y_ut,mag_z_ut"]
    for i in range(300):
        mag = ",".join(f"{v:.3f}" for v in rng.normal(30, 0.5, 3)) if i < 10 else ",,"
        rows.append(f"{i / 100:.2f}," + ",".join(f"{v:.4f}" for v in rng.normal(0, 0.1, 3)) + "," + mag)
    path = tmp_path / "short_mag.csv"
    path.write_text("\n".join(rows) + "\n")
    code, _, err = run_cli(capsys, "report", str(path), "-o", str(tmp_path / "r.html"))
    page = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert code == 0, err
    assert "No panels for the magnetometer: only 10 readings" in page


def test_log_binning_keeps_the_ends_that_used_to_crash():
    from studio.analysis.plots import _log_binned

    # 20 samples at 50 Hz: 10**log10(f) of the lowest bin rounds above it (bincount of −1 in the old code)
    f, p = psd_welch(np.random.default_rng(0).normal(size=20), 50.0)
    fb, pb = _log_binned(f[1:], p[1:])
    assert len(fb) >= 1 and np.all(np.isfinite(fb)) and np.all(np.isfinite(pb))
    assert np.all(np.diff(fb) > 0) and fb[0] >= f[1] and fb[-1] <= f[-1]
    # averaging in bins keeps a flat spectrum flat, at its level
    flat_f, flat_p = _log_binned(np.arange(1.0, 500.0), np.full(499, 3.0))
    assert np.allclose(flat_p, 3.0) and 10 < len(flat_f) <= 80
    assert _log_binned(np.array([]), np.array([]))[0].size == 0


def test_welch_averaging_smooths_the_spectrum_and_keeps_the_density():
    fs, sigma = 100.0, 0.3
    y = np.random.default_rng(7).normal(0, sigma, 6000)  # 60 s
    freqs, pxx = psd_welch(y, fs)
    f1, p1 = periodogram(y, fs=fs, window="hann", detrend="linear")  # one segment: the old estimate
    band = (freqs > 0.1 * fs / 2) & (freqs < 0.8 * fs / 2)
    band1 = (f1 > 0.1 * fs / 2) & (f1 < 0.8 * fs / 2)
    rel_std = np.std(pxx[band]) / np.mean(pxx[band])
    rel_std1 = np.std(p1[band1]) / np.mean(p1[band1])
    assert rel_std1 > 0.8  # χ² with 2 degrees of freedom: scatter as large as the level
    assert rel_std < 0.4 and rel_std < rel_std1 / 2.5
    white = sigma / math.sqrt(fs / 2)
    assert math.sqrt(np.mean(pxx[band])) == pytest.approx(white, rel=0.03)
    # a short record still averages at least 8 half-overlapping segments: coarser bins, not one periodogram
    short = y[:500]
    f_short, p_short = psd_welch(short, fs)
    assert f_short[1] - f_short[0] >= fs / (2 * len(short) / 9) - 1e-9
    sb = (f_short > 0.1 * fs / 2) & (f_short < 0.8 * fs / 2)
    assert math.sqrt(np.mean(p_short[sb])) == pytest.approx(white, rel=0.1)
