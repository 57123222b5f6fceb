"""`studio noise` and `studio report` end to end: recordings and CSVs of a simulated still board."""

from __future__ import annotations

import base64
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from studio.cli import main
from studio.samples import Sample
from studio.simulator import BoardParams, SimBoard
from studio.simulator.recorded import write_native_recording
from studio.sources import write_csv_samples

DROPPED = (500, 501, 502, 2000)
"""Readings the simulated link loses: two gaps, four missing samples."""
BOARD_FAST_PPM = 30.0


def write_recording(path: Path, seconds: float, seed: int = 5, header: dict | None = None) -> None:
    """A native-protocol recording of a still board at 100 Hz, in 5-reading USB chunks that reach the host
    1–5 ms late, on a host clock that runs 30 ppm slow against the board's. `header` adds header keys."""
    board = SimBoard(BoardParams(profile="still", seed=seed, rate_hz=100.0))
    rng = np.random.default_rng(seed)
    write_native_recording(path, board, seconds, header, chunk_readings=5, hello_host_s=50.0, dropped=DROPPED,
                           host_s=lambda t: 50.0 + t / (1 + BOARD_FAST_PPM * 1e-6) + rng.uniform(1e-3, 5e-3))


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("noise") / "still.sfr"
    write_recording(path, 60.0)
    return path


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


CONTRACT = {
    "accel": {"mean_g", "std_g", "noise_density_ug_rthz", "bias_instability_ug"},
    "gyro": {"mean_dps", "std_dps", "noise_density_mdps_rthz", "arw_deg_rthr", "bias_instability_dph"},
    "mag": {"mean_ut", "std_ut", "noise_density_nt_rthz"},
    "timing": {"rate_hz", "period_std_s", "period_max_s", "gaps", "drift_ppm"},
}


def test_json_follows_the_contract(recording, capsys):
    code, out, _ = run_cli(capsys, "noise", str(recording), "--json")
    assert code == 0
    obj = json.loads(out)
    for key, fields in CONTRACT.items():
        assert fields <= set(obj[key]), key
        for f in fields - {"gaps", "rate_hz", "period_std_s", "period_max_s", "drift_ppm"}:
            assert len(obj[key][f]) == 3 and all(isinstance(v, float) for v in obj[key][f])
    assert set(obj) == {"accel", "gyro", "mag", "pressure", "timing", "span_s"}
    assert obj["span_s"] == pytest.approx([0.0, 59.99], abs=0.011)  # still throughout: the whole record
    # the default simulated parts: FXOS8700 126 µg/√Hz and 100 nT/√Hz, FXAS21002 25 mdps/√Hz
    assert obj["accel"]["noise_density_ug_rthz"] == pytest.approx([126.0] * 3, rel=0.10)
    assert obj["gyro"]["noise_density_mdps_rthz"] == pytest.approx([25.0] * 3, rel=0.10)
    assert obj["mag"]["noise_density_nt_rthz"] == pytest.approx([100.0] * 3, rel=0.10)
    t = obj["timing"]
    assert t["gaps"] == 2 and t["missing_samples"] == 4 and t["dropped_seq"] == 4
    assert t["rate_hz"] == pytest.approx(100.0, rel=1e-5)
    assert t["period_max_s"] == pytest.approx(0.04, abs=2e-4)
    assert t["drift_ppm"] == pytest.approx(BOARD_FAST_PPM, abs=3.0)
    assert "NaN" not in out and "Infinity" not in out


def test_bundled_parts_and_user_figures(recording, capsys):
    code, out, _ = run_cli(capsys, "noise", str(recording), "--json", "--part", "fxos8700,fxas21002",
                           "--datasheet", "gyro.noise_density_mdps_rthz=10", "mag.std_ut=5")
    assert code == 0
    obj = json.loads(out)
    gyro = {c["key"]: c for c in obj["gyro"]["checks"]}
    assert gyro["gyro.noise_density_mdps_rthz"]["passed"] is False  # the user's 10 replaces FXAS21002's 25
    assert gyro["gyro.noise_density_mdps_rthz"]["source"] == "user"
    assert gyro["gyro.mean_dps"]["passed"] is True  # |offset| ≤ 3 °/s
    accel = {c["key"]: c for c in obj["accel"]["checks"]}["accel.noise_density_ug_rthz"]
    # the default tolerance is 0 %: the verdict is the plain comparison of the worst axis with 126
    assert accel["tolerance_pct"] == 0.0
    assert accel["passed"] is (max(abs(v) for v in obj["accel"]["noise_density_ug_rthz"]) <= 126.0)
    mag = {c["key"]: c for c in obj["mag"]["checks"]}
    assert mag["mag.std_ut"]["passed"] is True and mag["mag.noise_density_nt_rthz"]["limit"] == 100.0


def test_a_strict_tolerance_can_fail_a_borderline_part(recording, capsys):
    _, out, _ = run_cli(capsys, "noise", str(recording), "--json", "--tolerance-pct", "0",
                        "--datasheet", "gyro.noise_density_mdps_rthz=20")
    check = json.loads(out)["gyro"]["checks"][0]
    assert check["passed"] is False and check["tolerance_pct"] == 0.0
    _, out, _ = run_cli(capsys, "noise", str(recording), "--json", "--tolerance-pct", "40",
                        "--datasheet", "gyro.noise_density_mdps_rthz=20")
    assert json.loads(out)["gyro"]["checks"][0]["passed"] is True


def test_mpl3115_says_it_has_no_bundled_figure(recording, capsys):
    code, out, _ = run_cli(capsys, "noise", str(recording), "--part", "mpl3115")
    assert code == 0
    assert "MPL3115" in out and "pressure.std_pa" in out
    # the table names figures as the report does, with units, never by their JSON keys
    assert "noise density (mdps/√Hz)" in out and "board clock vs host (ppm, + = board fast)" in out
    assert "noise_density_mdps_rthz" not in out and "drift_ppm" not in out


def test_csv_input_has_no_host_times(tmp_path, capsys):
    board = SimBoard(BoardParams(profile="still", seed=2, rate_hz=50.0))
    samples = [Sample(t_s=r.t_us * 1e-6, accel_g=r.accel_g, gyro_dps=r.gyro_dps) for r in board.readings(3000)]
    path = tmp_path / "still.csv"
    with open(path, "w", newline="") as f:
        write_csv_samples(samples, f)
    code, out, _ = run_cli(capsys, "noise", str(path), "--json", "--skip-s", "10")
    assert code == 0
    obj = json.loads(out)
    assert set(obj) == {"accel", "gyro", "timing", "span_s"}
    assert obj["span_s"] == pytest.approx([10.0, 59.98], abs=1e-4)  # from the first sample, not the cut
    assert obj["timing"]["drift_ppm"] is None and obj["timing"]["dropped_seq"] is None
    assert obj["gyro"]["samples"] == 2500  # 10 s of 60 skipped
    assert obj["timing"]["rate_hz"] == pytest.approx(50.0, rel=1e-5)


@pytest.mark.parametrize("argv, message", [
    (["missing.csv"], "no such file"),
    (["GARBAGE", "--part", "fxos9999"], "unknown part"),
    (["GARBAGE", "--datasheet", "gyro.noise=3"], "has no figure"),
    (["GARBAGE", "--datasheet", "speed.x=3"], "sensor must be"),
    (["GARBAGE", "--datasheet", "gyro.std_dps"], "KEY=VALUE"),
    (["GARBAGE", "--datasheet", "gyro.std_dps=abc"], "not a number"),
    (["GARBAGE", "--rate", "-5"], "--rate"),
    (["GARBAGE"], "no samples"),
])
def test_unusable_input_is_a_one_line_error(tmp_path, capsys, argv, message):
    garbage = tmp_path / "garbage.bin"
    garbage.write_bytes(bytes(range(256)) * 20)
    argv = [str(garbage) if a == "GARBAGE" else str(tmp_path / a) if a.endswith(".csv") else a for a in argv]
    code, out, err = run_cli(capsys, "noise", *argv)
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1
    assert out == ""


def test_a_file_without_sensor_readings_is_refused(tmp_path, capsys):
    path = tmp_path / "temps.csv"
    path.write_text("t_s,temperature_c\n" + "".join(f"{i / 10},25.0\n" for i in range(100)))
    code, out, err = run_cli(capsys, "noise", str(path))
    assert code == 2 and "nothing to analyse" in err and out == ""


def test_plot_png_and_the_html_report(tmp_path, capsys):
    path = tmp_path / "short.sfr"
    write_recording(path, 20.0, seed=9)
    png = tmp_path / "noise.png"
    code, out, _ = run_cli(capsys, "noise", str(path), "--json", "--plot", str(png))
    assert code == 0 and json.loads(out)["timing"]["gaps"] == 1  # sample 2000 is past the 20 s
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    page_path = tmp_path / "report.html"
    code, out, _ = run_cli(capsys, "report", str(path), "-o", str(page_path), "--part", "fxos8700,fxas21002")
    assert code == 0 and "report.html" in out
    page = page_path.read_text(encoding="utf-8")
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(images) == 4
    assert all(base64.b64decode(i)[:4] == b"\x89PNG" for i in images)
    # self-contained: nothing to fetch, nothing to run
    assert not re.search(r'(src|href)="(https?:)?//', page) and "<script" not in page
    assert "PASS" in page and "gyro.noise_density_mdps_rthz" in page
    assert "dropped sequence numbers" in page

    code, _, err = run_cli(capsys, "noise", str(path), "--plot", str(tmp_path / "x.txt"))
    assert code == 2 and ".png or .html" in err


def test_report_without_plots_is_tables_only(recording, tmp_path, capsys):
    out_path = tmp_path / "tables.html"
    code, _, _ = run_cli(capsys, "report", str(recording), "-o", str(out_path), "--no-plots")
    page = out_path.read_text(encoding="utf-8")
    assert code == 0 and "<img" not in page and "noise density (mdps/√Hz)" in page


def test_matplotlib_is_not_imported_by_the_core():
    code = ("import sys, studio.analysis, studio.analysis.report, studio.commands.noise, studio.commands.report;"
            "print('matplotlib' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            cwd=Path(__file__).resolve().parent.parent, check=True)
    assert result.stdout.strip() == "False"


def test_no_timestamps_needs_the_rate(tmp_path, capsys):
    rng = np.random.default_rng(0)
    path = tmp_path / "untimed.csv"
    path.write_text("gyro_x_dps,gyro_y_dps,gyro_z_dps\n"
                    + "".join(",".join(repr(float(v)) for v in rng.normal(0, 0.1, 3)) + "\n" for _ in range(5000)))
    code, out, err = run_cli(capsys, "noise", str(path), "--json")
    assert code == 2 and "--rate" in err
    code, out, _ = run_cli(capsys, "noise", str(path), "--json", "--rate", "100")
    obj = json.loads(out)
    assert code == 0 and obj["timing"]["rate_hz"] is None
    assert obj["gyro"]["noise_density_mdps_rthz"] == pytest.approx([100.0 / np.sqrt(50)] * 3, rel=0.05)
    assert any("no board timestamps" in n for n in obj["timing"]["notes"])
    assert obj["span_s"] == pytest.approx([0.0, 49.99])  # placed by --rate: sample index / rate
