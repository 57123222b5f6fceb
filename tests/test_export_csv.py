"""`studio export --to csv|nxp-csv`: recorded sim sessions exported and compared with a direct decode."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from studio.calibration.accel import AccelCalibration
from studio.calibration.gyro import GyroOffset
from studio.calibration.magnetic import MagCalibration
from studio.calibration.store import save_magnetic, save_section
from studio.cli import main
from studio.device import decode_file
from studio.export import calibration_from_json
from studio.fusion import frames
from studio.recording import RecordingWriter
from studio.samples import Sample
from studio.sources import SAMPLE_COLUMNS
from studio.transports.sim import SimTransport

VECTOR_COLUMNS = list(SAMPLE_COLUMNS[1:10])
RAW = ["raw_" + c for c in VECTOR_COLUMNS]
MARKER = ["marker"]  # always last: the columns before it keep their places
FUSE = ["qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "compass_deg"]
OFFS = ["gyro_offset_x_dps", "gyro_offset_y_dps", "gyro_offset_z_dps"]
# Transcribed from the Toolbox source (Toolbox/Form.cs, checkBoxRecord_CheckedChanged), not from our constant
TOOLBOX_HEADER = (
    "On Time (s),Algorithm,Coordinates,Roll (deg),Pitch (deg),Compass (deg),Accelerometer (g) X,"
    "Accelerometer (g) Y,Accelerometer (g) Z,Magnetometer (uT) X,Magnetometer (uT) Y,Magnetometer (uT) Z,"
    "Gyroscope (deg/s) X,Gyroscope (deg/s) Y,Gyroscope (deg/s) Z,q0,q1,q2,q3,Ang Vel (deg/s) X,Ang Vel (deg/s) Y,"
    "Ang Vel (deg/s) Z,Acceleration (g) X,Acceleration (g) Y,Acceleration (g) Z,Hard iron (uT) X,Hard iron (uT) Y,"
    "Hard iron (uT) Z,Soft iron XX,Soft iron YY,Soft iron ZZ,Soft iron XY,Soft iron XZ,Soft iron YZ,Measurements,"
    "Fit Error %,Geomagnetic field (uT),Inclination (deg),Orientation error (deg) X,Orientation error (deg) Y,"
    "Orientation error (deg) Z,Gyro offset (deg/s) X,Gyro offset (deg/s) Y,Gyro offset (deg/s) Z,"
    "Gyro offset error (deg/s) X,Gyro offset error (deg/s) Y,Gyro offset error (deg/s) Z,Altitude (m),Temp (C)")

MAG_CAL = MagCalibration(model=10, hard_iron_ut=(12.0, -7.5, 30.25),
                         soft_iron_inv=((1.05, 0.02, -0.01), (0.02, 0.97, 0.03), (-0.01, 0.03, 0.99)),
                         field_ut=48.0, fit_error_pct=2.5, gaps_pct=10.0, variance_pct=1.0, wobble_pct=1.0,
                         inclination_deg=64.0, points_used=180)
ACCEL_CAL = AccelCalibration(model=7, offset_g=(0.01, -0.02, 0.03),
                             gain_inv=((1.01, 0.0, 0.0), (0.0, 0.99, 0.0), (0.0, 0.0, 1.02)))
GYRO_CAL = GyroOffset(offset_dps=(0.5, -0.25, 0.125), std_dps=(0.01, 0.01, 0.01), n_samples=300, duration_s=3.0)


def make_recording(path: Path, dialect: str = "native", reads: int = 40, seed: int = 1, header: dict | None = None,
                   read_bytes: int = 512) -> Path:
    """Records `reads` chunks of the simulated board, the way `studio record` does (no hardware)."""
    url = f"sim://?seed={seed}&speed=max&dialect={dialect}"
    transport = SimTransport(url)
    writer = RecordingWriter(path, {"device": url, "dialect": dialect, **(header or {})})
    try:
        for i in range(reads):
            writer.write_data(i * 0.01, transport.read(read_bytes, 0.1))
    finally:
        writer.close()
        transport.close()
    return path


def store_doc(tmp_path: Path, mag=MAG_CAL, accel=ACCEL_CAL, gyro=GYRO_CAL) -> dict:
    """A per-board calibration file as studio/calibration/store.py writes it."""
    save_magnetic("board", mag, tmp_path / "store")
    save_section("board", "accel", accel.to_json(), tmp_path / "store")
    save_section("board", "gyro", gyro.to_json(), tmp_path / "store")
    return json.loads((tmp_path / "store" / "board.json").read_text())


def samples_of(path: Path) -> list[Sample]:
    return [s for s in decode_file(path) if isinstance(s, Sample)]


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def cell(row: dict[str, str], name: str) -> float | None:
    return None if row[name] == "" else float(row[name])


def vec(row, names):
    vals = [cell(row, n) for n in names]
    return None if any(v is None for v in vals) else tuple(vals)


@pytest.mark.parametrize("dialect", ["native", "nxp", "motioncal"])
def test_csv_matches_direct_decode(tmp_path, capsys, dialect):
    rec = make_recording(tmp_path / "s.sfr", dialect)
    out = tmp_path / "s.csv"
    assert main(["export", str(rec), "--to", "csv", "-o", str(out)]) == 0
    header, rows = read_csv(out)
    assert header == list(SAMPLE_COLUMNS) + RAW + MARKER
    direct = samples_of(rec)
    assert len(direct) > 20 and len(rows) == len(direct)
    for s, row in zip(direct, rows):
        assert cell(row, "t_s") == s.t_s
        assert vec(row, VECTOR_COLUMNS[:3]) == s.accel_g == vec(row, RAW[:3])
        assert vec(row, VECTOR_COLUMNS[3:6]) == s.gyro_dps == vec(row, RAW[3:6])
        assert vec(row, VECTOR_COLUMNS[6:9]) == s.mag_ut == vec(row, RAW[6:9])
        assert cell(row, "pressure_pa") == s.pressure_pa
        assert cell(row, "temperature_c") == s.temperature_c
    err = capsys.readouterr().err
    assert "calibrated columns are the raw values" in err
    assert f"wrote {len(direct)} samples" in err


def test_header_calibration_is_applied_and_raw_kept(tmp_path, capsys):
    rec = make_recording(tmp_path / "s.sfr", header={"calibration": store_doc(tmp_path)})
    out = tmp_path / "s.csv"
    assert main(["export", str(rec), "--to", "csv", "-o", str(out)]) == 0
    _, rows = read_csv(out)
    direct = samples_of(rec)
    assert len(rows) == len(direct)
    for s, row in zip(direct, rows):
        assert vec(row, RAW[6:9]) == s.mag_ut and vec(row, RAW[:3]) == s.accel_g
        np.testing.assert_allclose(vec(row, VECTOR_COLUMNS[6:9]), MAG_CAL.apply(s.mag_ut), rtol=0, atol=1e-12)
        np.testing.assert_allclose(vec(row, VECTOR_COLUMNS[:3]), ACCEL_CAL.apply(s.accel_g), rtol=0, atol=1e-12)
        np.testing.assert_allclose(vec(row, VECTOR_COLUMNS[3:6]), GYRO_CAL.apply(s.gyro_dps), rtol=0, atol=1e-12)
    assert vec(rows[0], VECTOR_COLUMNS[6:9]) != vec(rows[0], RAW[6:9])
    assert "calibrated columns are the raw values" not in capsys.readouterr().err


def test_calibration_file_overrides_header(tmp_path):
    rec = make_recording(tmp_path / "s.sfr", header={"calibration": store_doc(tmp_path)})
    other = MagCalibration(model=4, hard_iron_ut=(-40.0, 5.0, 1.0), field_ut=50.0, fit_error_pct=3.0)
    path = save_magnetic("other", other, tmp_path / "store2")
    out = tmp_path / "s.csv"
    assert main(["export", str(rec), "--to", "csv", "-o", str(out), "--calibration", str(path)]) == 0
    _, rows = read_csv(out)
    s = samples_of(rec)[3]
    np.testing.assert_allclose(vec(rows[3], VECTOR_COLUMNS[6:9]), other.apply(s.mag_ut), atol=1e-12)
    # only the file's calibrations apply: its accel section is absent, so accel stays raw
    assert vec(rows[3], VECTOR_COLUMNS[:3]) == s.accel_g


def test_one_algorithm_keeps_the_design_layout_and_equals_studio_fuse(tmp_path):
    rec = make_recording(tmp_path / "s.sfr", reads=60)
    out, fused = tmp_path / "e.csv", tmp_path / "f.csv"
    assert main(["export", str(rec), "--to", "csv", "-o", str(out), "--algorithm", "kalman9"]) == 0
    assert main(["fuse", str(rec), "--algorithm", "kalman9", "--frame", "NED", "-o", str(fused)]) == 0
    header, rows = read_csv(out)
    assert header == list(SAMPLE_COLUMNS) + RAW + FUSE + OFFS + MARKER
    fheader, frows = read_csv(fused)
    assert len(rows) == len(frows) == len(samples_of(rec))
    filled = 0
    for row, frow in zip(rows, frows):
        for name in FUSE + OFFS:
            a, b = cell(row, name), cell(frow, name)
            assert (a is None) == (b is None), name
            if a is not None:
                assert a == pytest.approx(b, rel=1e-8, abs=1e-9)
                filled += 1
    assert filled > len(rows)  # the orientation is there for most rows, not all empty


def test_several_algorithms_are_prefixed(tmp_path):
    rec = make_recording(tmp_path / "s.sfr")
    one, many = tmp_path / "one.csv", tmp_path / "many.csv"
    assert main(["export", str(rec), "--to", "csv", "-o", str(one), "-a", "ecompass"]) == 0
    assert main(["export", str(rec), "--to", "csv", "-o", str(many), "-a", "kalman9,ecompass", "-a", "tilt"]) == 0
    header, rows = read_csv(many)
    base = list(SAMPLE_COLUMNS) + RAW
    assert header == base + [f"kalman9_{c}" for c in FUSE + OFFS] + [f"ecompass_{c}" for c in FUSE] + \
        [f"tilt_{c}" for c in FUSE] + MARKER
    _, rows1 = read_csv(one)
    assert [r["ecompass_qw"] for r in rows] == [r["qw"] for r in rows1]


def test_all_and_altitude_names_do_not_clash(tmp_path):
    rec = make_recording(tmp_path / "s.sfr")
    out = tmp_path / "a.csv"
    assert main(["export", str(rec), "--to", "csv", "-o", str(out), "-a", "altitude"]) == 0
    header, rows = read_csv(out)
    assert len(header) == len(set(header))
    assert "altitude_m" in header and "altitude_temperature_c" in header
    assert any(r["altitude_m"] for r in rows)
    assert main(["export", str(rec), "--to", "csv", "-o", str(out), "-a", "all", "--force"]) == 0
    header, _ = read_csv(out)
    assert {"kalman9_qw", "kalman6_qw", "tilt_qw", "altitude_altitude_m"} <= set(header)


def test_nxp_csv_is_the_toolbox_column_set(tmp_path):
    rec = make_recording(tmp_path / "s.sfr", reads=60)
    out = tmp_path / "n.csv"
    assert main(["export", str(rec), "--to", "nxp-csv", "-o", str(out), "--frame", "NED"]) == 0
    text = out.read_bytes().decode("utf-8")
    assert "\n" not in text and text.endswith("\r")
    lines = text.split("\r")[:-1]
    assert lines[0] == TOOLBOX_HEADER
    direct = samples_of(rec)
    assert len(lines) - 1 == len(direct)
    from studio.export import load_session
    from studio.export.session import fuse

    res, _ = fuse(load_session(rec), "kalman9", "NED")
    for i, (s, line) in enumerate(zip(direct, lines[1:])):
        f = line.split(",")
        assert len(f) == 49 and f[1] == "Acc+Mag+Gyro" and f[2] == "Aerospace"
        assert float(f[0]) == pytest.approx(s.t_s, abs=5e-4)
        np.testing.assert_allclose([float(v) for v in f[6:9]], frames.device_accel("NED", s.accel_g), atol=5e-4)
        np.testing.assert_allclose([float(v) for v in f[9:12]], frames.device_vec("NED", s.mag_ut), atol=0.05 + 1e-9)
        q = [float(v) for v in f[15:19]]
        assert q[0] >= 0
        if np.isfinite(res.quat_wxyz[i]).all():
            expect = res.quat_wxyz[i] * (1 if res.quat_wxyz[i][0] >= 0 else -1)
            np.testing.assert_allclose(q, expect, atol=5e-5 + 1e-9)
            assert float(f[5]) == pytest.approx(res.angles_deg[i][3], abs=0.05 + 1e-9)
        else:
            assert q == [1.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("frame, expect", [("NED", (-7.5, 12.0, -30.25)), ("Android", (12.0, -7.5, 30.25))])
def test_nxp_csv_magnetics_in_the_frame_device_axes(tmp_path, frame, expect):
    rec = make_recording(tmp_path / "s.sfr", header={"calibration": {"magnetic": MAG_CAL.to_json()}})
    out = tmp_path / "n.csv"
    assert main(["export", str(rec), "--to", "nxp-csv", "-o", str(out), "--frame", frame, "-a", "ecompass"]) == 0
    f = out.read_bytes().decode().split("\r")[5].split(",")
    assert f[1] == "Acc+Mag" and f[2] == ("Aerospace" if frame == "NED" else "Android")
    assert tuple(float(v) for v in f[25:28]) == pytest.approx(expect, abs=0.05 + 1e-9)
    assert float(f[34]) == 180 and float(f[35]) == pytest.approx(2.5) and float(f[36]) == pytest.approx(48.0)


def test_nxp_csv_uses_the_board_mag_packets(tmp_path):
    rec = make_recording(tmp_path / "s.sfr", "nxp", reads=80)
    events = [e for e in decode_file(rec) if getattr(e, "kind", None) == "mag_cal"]
    assert events, "the NXP emulator sends type-6 calibration packets"
    out = tmp_path / "n.csv"
    assert main(["export", str(rec), "--to", "nxp-csv", "-o", str(out)]) == 0
    last = out.read_bytes().decode().split("\r")[-2].split(",")
    assert last[2] == "Aerospace"  # the board's own frame when --frame is not given
    assert float(last[35]) == pytest.approx(events[-1].fields["fit_error_pct"], abs=0.05)
    assert float(last[34]) == events[-1].fields["buffer_count"]


@pytest.mark.parametrize("argv, message", [
    (["--to", "csv", "-a", "nope"], "unknown algorithm"),
    (["--to", "csv", "--frame", "ENU"], "unknown frame"),
    (["--to", "nxp-csv", "-a", "kalman9,tilt"], "one --algorithm"),
    (["--to", "nxp-csv", "-a", "altitude"], "no algorithm for"),
    (["--to", "rrd", "-o", "-"], "needs a file name"),
])
def test_bad_options_exit_2_with_one_line(tmp_path, capsys, argv, message):
    rec = make_recording(tmp_path / "s.sfr", reads=10)
    if "-o" not in argv:
        argv = argv + ["-o", str(tmp_path / "o.csv")]
    assert main(["export", str(rec)] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and err.count("\n") == 0


def test_unusable_inputs_exit_2(tmp_path, capsys):
    garbage = tmp_path / "g.bin"
    garbage.write_bytes(bytes(range(256)) * 8)
    bad_cal = tmp_path / "bad.json"
    bad_cal.write_text('{"sections": {"magnetic": {"current": {"hard_iron_ut": [1, 2]}}}}')
    rec = make_recording(tmp_path / "s.sfr", reads=10)
    cases = [([str(tmp_path / "missing.sfr")], "no such file"), ([str(tmp_path)], "directory"),
             ([str(garbage)], "no samples"), ([str(rec), "--calibration", str(bad_cal)], "bad.json"),
             ([str(rec), "--calibration", str(tmp_path / "none.json")], "no such calibration file")]
    for args, message in cases:
        assert main(["export", *args, "--to", "csv", "-o", str(tmp_path / "o.csv")]) == 2, args
        err = capsys.readouterr().err.strip()
        assert message in err and err.count("\n") == 0, err
    assert main(["export", str(rec), "--to", "csv", "-o", str(rec)]) == 2
    assert "overwrite" in capsys.readouterr().err
    assert rec.read_bytes().startswith(b"SFSREC1\n")


def test_stdout_output(tmp_path, capsys):
    rec = make_recording(tmp_path / "s.sfr", reads=10)
    assert main(["export", str(rec), "--to", "csv", "-o", "-"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split(",") == list(SAMPLE_COLUMNS) + RAW + MARKER and len(lines) == 1 + len(samples_of(rec))


_json = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=5),
                     lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
                         st.sampled_from(["magnetic", "accel", "gyro", "sections", "current", "hard_iron_ut",
                                          "soft_iron_inv", "offset_g", "gain_inv", "offset_dps", "model"]),
                         inner, max_size=5), max_leaves=20)


@settings(max_examples=200, deadline=None)
@given(_json)
def test_calibration_parser_never_crashes(obj):
    try:
        cal = calibration_from_json(obj, "x")
    except ValueError:
        return
    assert set(cal.applied) <= {"accel", "gyro", "mag"}
    assert (cal.source == "none") == (not cal.applied)


def test_calibration_shapes_are_all_accepted(tmp_path):
    doc = store_doc(tmp_path)
    assert calibration_from_json(doc, "f").applied == ("accel", "gyro", "mag")
    assert calibration_from_json(doc["sections"], "f").applied == ("accel", "gyro", "mag")
    assert calibration_from_json(MAG_CAL.to_json(), "f").magnetic == MAG_CAL
    # NXP's power-on default changes nothing and is reported as no calibration
    assert calibration_from_json({"magnetic": MagCalibration().to_json()}, "f").applied == ()
    assert math.isclose(calibration_from_json(doc, "f").gyro.offset_dps[0], 0.5)


def test_progress_bars_only_when_asked_or_on_a_terminal(tmp_path, capsys):
    import io

    from studio.export import load_session
    from studio.export.csv_export import export_csv
    from studio.export.progress import SILENT, terminal_progress

    rec = make_recording(tmp_path / "s.sfr", reads=10)
    with terminal_progress(None) as progress:  # pytest's stderr is not a TTY
        assert progress is SILENT
    with terminal_progress(True) as progress:
        assert export_csv(load_session(rec, progress=progress), io.StringIO(), ["tilt"], "NED", progress) > 0
    err = capsys.readouterr().err
    assert "reading s.sfr" in err and "writing CSV" in err and "100%" in err


def test_plain_raw_byte_files_export_too(tmp_path):
    from studio.recording import DATA, iter_records

    rec = make_recording(tmp_path / "s.sfr", reads=20)
    raw = tmp_path / "s.bin"
    raw.write_bytes(b"".join(r.payload for r in iter_records(rec) if r.kind == DATA))
    out = tmp_path / "r.csv"
    assert main(["export", str(raw), "--to", "csv", "-o", str(out), "--dialect", "native"]) == 0
    _, rows = read_csv(out)
    direct = samples_of(rec)
    assert [cell(r, "t_s") for r in rows] == [s.t_s for s in direct]
    assert main(["export", str(raw), "--to", "csv", "-o", str(out), "--force"]) == 0  # auto-detected dialect
    assert len(read_csv(out)[1]) == len(direct)
