"""Damaged and unusable inputs through the real CLI: every fault is counted or refused in one line, never a traceback."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import studio.commands.decode
from studio import recording
from studio.cli import main
from studio.export import load_session
from studio.simulator import BoardParams, SimBoard
from studio.simulator.recorded import write_native_recording
from studio.sources import load_csv_arrays, readings_problem
from tests.test_export_csv import make_recording
from tests.test_sources import csv_files, per_row

ROOT = Path(__file__).resolve().parent.parent
UNWRITABLE_DIR = Path("/sys")
"""A folder nobody may create files in, root included (this machine's tests run as root)."""


def damage(data: bytes, seed: int, runs: int = 15, flips: int = 15) -> bytes:
    """`data` with `runs` inserted runs of random bytes and `flips` flipped bits, after the magic (so it
    stays a recording)."""
    rng = np.random.default_rng(seed)
    out = bytearray(data)
    for _ in range(runs):
        at = int(rng.integers(len(recording.MAGIC), len(out)))
        out[at:at] = rng.integers(0, 256, int(rng.integers(8, 160)), dtype=np.uint8).tobytes()
    for _ in range(flips):
        at = int(rng.integers(len(recording.MAGIC), len(out)))
        out[at] ^= 1 << int(rng.integers(0, 8))
    return bytes(out)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """(clean, damaged) native recordings of the simulated board: 15 garbage runs and 15 flipped bits."""
    folder = tmp_path_factory.mktemp("faults")
    clean = make_recording(folder / "clean.sfr", reads=200, read_bytes=256)
    damaged = folder / "damaged.sfr"
    damaged.write_bytes(damage(clean.read_bytes(), seed=15))
    return clean, damaged


@pytest.fixture()
def text_csv(tmp_path) -> Path:
    """A studio CSV with every column the commands read, and text in every cell."""
    path = tmp_path / "text.csv"
    path.write_text("t_s,accel_x_g,accel_y_g,accel_z_g,gyro_x_dps,gyro_y_dps,gyro_z_dps,mag_x_ut,mag_y_ut,mag_z_ut,"
                    "pressure_pa\n" + "".join(",".join(f"w{i}{j}" for j in range(11)) + "\n" for i in range(50)))
    return path


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def stats_of(out: str) -> dict:
    last = json.loads(out.splitlines()[-1])
    assert last["kind"] == "stats"
    return last


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("studio: error: "), err
    assert "Traceback" not in err
    return lines[0]


# ------------------------------------------------------------------------------------ decode counts damage

def test_decode_of_a_damaged_recording_counts_what_the_reader_skipped(recordings, tmp_path, capsys):
    clean, damaged = recordings
    code, out, err = run(capsys, "decode", damaged)
    assert code == 0 and err == ""
    stats = stats_of(out)
    assert stats["damaged_bytes"] > 0 and stats["damaged_records"] > 0
    assert stats["errors"] >= stats["damaged_records"] > 0
    samples = sum(1 for line in out.splitlines() if json.loads(line)["kind"] == "sample")

    # the same numbers as `studio export` says, and as the recording reader itself reports
    code, _, err = run(capsys, "export", damaged, "--to", "csv", "-o", tmp_path / "out.csv")
    assert code == 0
    m = re.search(r"skipped (\d+) damaged bytes at byte [\d, .]+ \((\d+) damaged records?\)", err)
    assert m, err
    assert (int(m.group(1)), int(m.group(2))) == (stats["damaged_bytes"], stats["damaged_records"])
    report = load_session(damaged).report
    assert (report.damaged_bytes, report.damaged_records) == (stats["damaged_bytes"], stats["damaged_records"])

    # the clean original says 0 in the same fields, and had more samples
    code, out, _ = run(capsys, "decode", clean)
    clean_stats = stats_of(out)
    assert (clean_stats["damaged_bytes"], clean_stats["damaged_records"], clean_stats["errors"]) == (0, 0, 0)
    assert sum(1 for line in out.splitlines() if json.loads(line)["kind"] == "sample") > samples


def test_decode_to_csv_says_the_damage_on_stderr(recordings, capsys):
    _, damaged = recordings
    code, out, err = run(capsys, "decode", damaged, "--format", "csv")
    assert code == 0 and out.startswith("t_s,")
    m = re.fullmatch(r"studio decode: .*: (\d+) errors \((\d+) damaged records, (\d+) damaged bytes skipped\)\n", err)
    assert m, err
    assert int(m.group(1)) >= int(m.group(2)) > 0 and int(m.group(3)) > 0


def test_decode_with_a_limit_counts_the_damage_read_so_far(recordings, capsys):
    _, damaged = recordings
    _, out, _ = run(capsys, "decode", damaged)
    full = stats_of(out)
    code, out, _ = run(capsys, "decode", damaged, "--limit", "40")
    part = stats_of(out)
    assert code == 0 and len(out.splitlines()) == 41
    # the damage is spread over the file: the first messages have been through some of it, not all
    assert 0 < part["damaged_records"] < full["damaged_records"]
    assert part["damaged_bytes"] < full["damaged_bytes"] and part["errors"] >= part["damaged_records"]


def test_a_raw_byte_file_keeps_its_stats(recordings, tmp_path, capsys):
    clean, _ = recordings
    raw = tmp_path / "raw.bin"
    raw.write_bytes(b"".join(r.payload for r in recording.iter_records(clean) if r.kind == recording.DATA))
    code, out, _ = run(capsys, "decode", raw)
    stats = stats_of(out)
    assert code == 0 and stats["errors"] == 0 and stats["messages"] > 0
    assert "damaged_bytes" not in stats and "damaged_records" not in stats  # no records, nothing of theirs to lose


def test_a_reader_closed_early_still_reports(tmp_path):
    path = tmp_path / "early.sfr"
    path.write_bytes(recording.MAGIC + b"garbage" + recording.encode_record(recording.DATA, 0.0, b"x") * 3)
    report: list = []
    records = recording.iter_records(path, report)
    next(records)
    assert report == []
    records.close()
    assert len(report) == 1 and report[0].records == 1
    assert (report[0].damaged_bytes, report[0].damaged_records) == (len(b"garbage"), 1)


# ------------------------------------------------------------------------------------ output paths

def _commands(rec: Path, csv_path: Path) -> dict[str, list]:
    """argv per command that writes a file, with OUT where the output goes; the inputs are never read
    when OUT is bad (they do not even exist)."""
    return {
        "decode": ["decode", rec, "-o", "OUT"],
        "fuse": ["fuse", csv_path, "-a", "tilt", "-o", "OUT"],
        "export": ["export", rec, "--to", "csv", "-o", "OUT"],
        "noise": ["noise", rec, "--plot", "OUT"],
        "report": ["report", rec, "-o", "OUT"],
        "magcal": ["magcal", csv_path, "--motioncal-packet", "OUT"],
        "record": ["record", "sim://", "-o", "OUT", "--duration", "0.2"],
    }


@pytest.mark.parametrize("command", ["decode", "fuse", "export", "noise", "report", "magcal", "record"])
@pytest.mark.parametrize("where", ["missing folder", "a folder", "under a file", "unwritable folder"])
def test_a_bad_output_path_is_one_line_before_any_input_is_read(tmp_path, capsys, command, where):
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    suffix = ".png" if command == "noise" else ".out"
    out = {"missing folder": tmp_path / "no-such-folder" / f"out{suffix}",
           "a folder": tmp_path,
           "under a file": a_file / f"out{suffix}",
           "unwritable folder": UNWRITABLE_DIR / f"studio-faults-{os.getpid()}{suffix}"}[where]
    argv = [str(out) if a == "OUT" else a for a in _commands(tmp_path / "missing.sfr", tmp_path / "missing.csv")[command]]
    code, stdout, err = run(capsys, *argv)
    line = one_error_line(err)
    assert code == 2 and stdout == ""
    assert str(out) in line and "missing.s" not in line and "missing.c" not in line  # the input was never looked at
    assert not out.is_file() and sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_devices_and_stdout_stay_writable(recordings, capsys):
    clean, _ = recordings
    for argv in (["decode", clean, "-o", "/dev/null"], ["export", clean, "--to", "csv", "-o", "/dev/null"],
                 ["decode", clean, "-o", "-"]):
        code, out, err = run(capsys, *argv)
        assert code == 0, err
    assert stats_of(out)["errors"] == 0  # "-" is stdout
    result = subprocess.run([sys.executable, "-m", "studio", "decode", str(clean), "-o", "/dev/stdout"],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0 and json.loads(result.stdout.splitlines()[-1])["kind"] == "stats"


def test_a_failed_write_is_one_line(recordings, capsys):
    clean, _ = recordings
    code, _, err = run(capsys, "decode", clean, "-o", "/dev/full")
    assert code == 2 and "cannot write /dev/full: No space left on device" in one_error_line(err)
    assert os.path.exists("/dev/full")  # a device is never removed


def test_noise_checks_the_plot_name_before_reading(tmp_path, capsys):
    code, _, err = run(capsys, "noise", tmp_path / "missing.csv", "--plot", tmp_path / "x.txt")
    assert code == 2 and ".png or .html" in one_error_line(err)


# ------------------------------------------------------------------------------------ the last-resort guard

def test_an_unexpected_exception_is_one_line_naming_the_command(capsys, monkeypatch):
    def broken(args):
        raise RuntimeError("boom\nwith a second line")

    monkeypatch.setattr(studio.commands.decode, "run", broken)
    monkeypatch.delenv("STUDIO_DEBUG", raising=False)
    code, out, err = run(capsys, "decode", "whatever")
    line = one_error_line(err)
    assert code == 1 and out == ""
    assert "decode" in line and "RuntimeError: boom with a second line" in line and "STUDIO_DEBUG=1" in line

    monkeypatch.setenv("STUDIO_DEBUG", "1")
    code, _, err = run(capsys, "decode", "whatever")
    assert code == 1 and "Traceback" in err and "in broken" in err
    assert err.strip().splitlines()[-1].startswith("studio: error: decode failed unexpectedly: RuntimeError")


def test_through_the_real_console_script_no_traceback_appears(recordings, text_csv, tmp_path):
    _, damaged = recordings

    def studio_cli(*argv):
        env = {k: v for k, v in os.environ.items() if k != "STUDIO_DEBUG"}
        return subprocess.run([sys.executable, "-m", "studio", *map(str, argv)], capture_output=True, text=True,
                              cwd=ROOT, env=env, timeout=120)

    r = studio_cli("decode", damaged)
    stats = json.loads(r.stdout.splitlines()[-1])
    assert r.returncode == 0 and r.stderr == ""
    assert stats["kind"] == "stats" and stats["errors"] >= stats["damaged_records"] > 0

    for argv in (["decode", damaged, "-o", tmp_path / "nowhere" / "x.jsonl"],
                 ["fuse", text_csv, "-a", "kalman9"],
                 ["noise", text_csv, "--plot", UNWRITABLE_DIR / "x.png"]):
        r = studio_cli(*argv)
        assert r.returncode == 2 and r.stdout == "", (argv, r.stdout)
        one_error_line(r.stderr)


# ------------------------------------------------------------------------------------ noise plots of any length

def still_recording(path: Path, seconds: float, rate_hz: float, seed: int) -> Path:
    """A native recording of a still board, straight from the simulator."""
    board = SimBoard(BoardParams(profile="still", seed=seed, rate_hz=rate_hz))
    return write_native_recording(path, board, seconds)


@pytest.mark.parametrize("seconds, rate_hz, report", [(3.5, 25.0, True), (0.8, 100.0, False)])
def test_noise_plot_of_a_short_recording_is_drawn(tmp_path, capsys, seconds, rate_hz, report):
    # 3.5 s at 25 Hz is a frequency grid whose lowest bin edge rounded above the lowest frequency
    rec = still_recording(tmp_path / "short.sfr", seconds, rate_hz, seed=0)
    png, page = tmp_path / "short.png", tmp_path / "short.html"
    code, out, err = run(capsys, "noise", rec, "--json", "--plot", png)
    assert code == 0, err
    assert set(json.loads(out)) >= {"accel", "gyro", "timing"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if report:  # the page draws the same panels one by one
        code, _, err = run(capsys, "report", rec, "-o", page)
        assert code == 0 and page.read_text(encoding="utf-8").count("data:image/png;base64,") == 4, err


@pytest.mark.parametrize("rate_hz", [25.0, 50.0, 99.99, 100.0, 200.0])
def test_log_binning_takes_every_frequency_grid(rate_hz):
    from studio.analysis.plots import _log_binned

    for n in range(16, 1200, 7):
        f = np.fft.rfftfreq(n, 1 / rate_hz)[1:]
        p = np.linspace(1.0, 2.0, len(f))
        fb, pb = _log_binned(f, p)
        assert len(fb) and np.all((fb >= f[0] * (1 - 1e-12)) & (fb <= f[-1] * (1 + 1e-12)))
        assert np.all((pb >= 1.0 - 1e-12) & (pb <= 2.0 + 1e-12))
    fb, pb = _log_binned(np.array([0.0, np.nan]), np.array([1.0, 1.0]))
    assert len(fb) == 0 and len(pb) == 0


def test_an_empty_timing_panel_says_why(tmp_path):
    from matplotlib.figure import Figure

    from studio.analysis.plots import _draw_histogram
    from studio.analysis.session import SessionArrays, evaluate
    from studio.samples import Sample

    rng = np.random.default_rng(1)
    samples = [Sample(t_s=None, gyro_dps=tuple(rng.normal(0, 0.1, 3))) for _ in range(500)]
    ev = evaluate(SessionArrays.from_samples(samples), [], 10.0, rate_hz=100.0)
    ax = Figure().add_subplot(1, 1, 1)
    _draw_histogram(ax, ev)
    assert any("no sample periods" in t.get_text() for t in ax.texts)


# ------------------------------------------------------------------------------------ unusable readings

@pytest.mark.parametrize("argv, missing", [
    (["fuse", "IN", "-a", "kalman9"], "accelerometer"),
    (["fuse", "IN", "-a", "gyro", "-o", "OUT"], "gyroscope"),
    (["magcal", "IN", "--json"], "magnetometer"),
    (["accelcal", "IN", "--json"], "accelerometer"),
    (["noise", "IN", "--json"], "nothing to analyse"),
    (["noise", "IN", "--rate", "100", "--plot", "OUT"], "nothing to analyse"),
])
def test_a_csv_of_text_values_is_refused_in_one_line(text_csv, tmp_path, capsys, argv, missing):
    out = tmp_path / "out.png"
    code, stdout, err = run(capsys, *[text_csv if a == "IN" else out if a == "OUT" else a for a in argv])
    line = one_error_line(err)
    assert code == 2 and stdout == "" and missing in line and "50 samples" in line
    assert not out.exists()


@pytest.mark.parametrize("body", ["", "nan", "inf", "-inf", " "])
def test_empty_nan_and_infinite_cells_are_no_readings(tmp_path, capsys, body):
    path = tmp_path / "blank.csv"
    path.write_text("t_s,mag_x_ut,mag_y_ut,mag_z_ut,accel_x_g,accel_y_g,accel_z_g\n"
                    + "".join(f"{i / 100},{body},{body},{body},{body},{body},{body}\n" for i in range(40)))
    for argv in (["magcal", path], ["accelcal", path], ["fuse", path, "-a", "tilt"], ["noise", path]):
        code, out, err = run(capsys, *argv)
        assert code == 2 and out == "" and "readings (40 samples" in one_error_line(err), argv


def test_fuse_refuses_an_input_without_the_sensor_the_algorithm_reads(tmp_path, capsys):
    path = tmp_path / "accel.csv"
    path.write_text("t_s,accel_x_g,accel_y_g,accel_z_g\n" + "".join(f"{i / 100},0,0,1\n" for i in range(20)))
    code, out, err = run(capsys, "fuse", path, "-a", "ecompass")
    assert code == 2 and out == "" and "no magnetometer readings" in one_error_line(err)
    code, out, _ = run(capsys, "fuse", path, "-a", "tilt")
    assert code == 0 and len(out.splitlines()) == 21  # what it needs is there: one row per input row
    text_times = tmp_path / "text-times.csv"
    text_times.write_text(path.read_text().replace("0.", "t."))
    code, out, err = run(capsys, "fuse", text_times, "-a", "tilt")
    assert code == 2 and "no time readings" in one_error_line(err)


def test_a_few_good_readings_among_text_are_used(tmp_path, capsys):
    path = tmp_path / "mixed.csv"
    rows = [f"{i / 100},bad,0,1" if i % 3 else f"{i / 100},0,0,1" for i in range(60)]
    path.write_text("t_s,accel_x_g,accel_y_g,accel_z_g\n" + "\n".join(rows) + "\n")
    code, out, err = run(capsys, "fuse", path, "-a", "tilt")
    assert code == 0 and len(out.splitlines()) == 61 and "dropped" in err


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(csv_files(), st.sampled_from([("mag_ut",), ("accel_g",), ("accel_g", "gyro_dps"), ("t_s",)]),
       st.booleans())
def test_both_readers_give_the_same_verdict(data, needed, any_of):
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "in.csv"
        path.write_bytes(data)
        samples = per_row(path)
        if isinstance(samples, type):
            return  # an unreadable file: that both readers fail alike is tests/test_sources.py's
        assert readings_problem(path, samples, needed, any_of) == readings_problem(path, load_csv_arrays(path),
                                                                                   needed, any_of)


# ------------------------------------------------------------------------------------ decode never raises

def decode_stats(capsys, path: Path, *extra: str) -> dict:
    code, out, err = run(capsys, "decode", path, *extra)
    assert code == 0 and "Traceback" not in err, err
    return stats_of(out)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=3000), st.sampled_from(["auto", "native", "nxp", "motioncal", "hid"]),
       st.booleans())
def test_decode_of_arbitrary_bytes_ends_with_a_stats_line(tmp_path, capsys, data, dialect, as_recording):
    path = tmp_path / "any.bin"
    path.write_bytes((recording.MAGIC if as_recording else b"") + data)
    stats = decode_stats(capsys, path, "--dialect", dialect)
    assert stats["bytes"] <= len(data)
    if as_recording:
        assert stats["errors"] >= stats["damaged_records"] and (stats["damaged_records"] > 0) == (len(data) > 0)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.integers(min_value=0), st.binary(min_size=1, max_size=64)), max_size=6),
       st.lists(st.tuples(st.integers(min_value=0), st.integers(min_value=1, max_value=255)), max_size=6))
def test_decode_of_a_recording_with_any_damage_counts_it(tmp_path, capsys, recordings, inserts, flips):
    clean, _ = recordings
    data = bytearray(clean.read_bytes())
    body = len(data) - len(recording.MAGIC)
    for at, junk in inserts:
        at = len(recording.MAGIC) + at % body
        data[at:at] = junk
    for at, xor in flips:
        data[len(recording.MAGIC) + at % body] ^= xor
    path = tmp_path / "any.sfr"
    path.write_bytes(bytes(data))
    stats = decode_stats(capsys, path)
    report = load_session(path).report
    assert (stats["damaged_bytes"], stats["damaged_records"]) == (report.damaged_bytes, report.damaged_records)
    assert stats["errors"] >= stats["damaged_records"]
    # a CRC-32 catches every inserted run and changed byte: any damage at all is a damaged record, counted
    assert (stats["damaged_records"] > 0) == (bytes(data) != clean.read_bytes())
