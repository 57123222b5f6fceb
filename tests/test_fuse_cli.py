"""`studio fuse`: the output contract (columns, one row per input row, empty cells until ready), errors."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from studio.cli import main
from studio.fusion import make_estimator
from studio.sources import write_csv_samples
from studio.samples import Sample
from tests.test_fusion_algorithms import synth

BASE = ["t_s", "qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "compass_deg"]
OFFS = ["gyro_offset_x_dps", "gyro_offset_y_dps", "gyro_offset_z_dps"]


@pytest.fixture()
def sample_csv(tmp_path):
    d = synth(6.0, rate_hz=100.0, seed=9, rest_s=2.0)
    samples = []
    for i in range(len(d["t"])):
        samples.append(Sample(t_s=float(d["t"][i]), accel_g=tuple(d["acc"][i]), gyro_dps=tuple(d["gyr"][i]),
                              mag_ut=None if i % 2 else tuple(d["mag"][i]), pressure_pa=100000.0 - i,
                              temperature_c=21.5))
    samples[50] = Sample(t_s=samples[50].t_s, accel_g=(math.nan, 0.0, 1.0), gyro_dps=samples[50].gyro_dps)
    path = tmp_path / "in.csv"
    with open(path, "w", newline="") as f:
        write_csv_samples(samples, f)
    return path, samples


def read(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


@pytest.mark.parametrize("alg", ["kalman9", "kalman6", "Q6AG"])
def test_kalman_output_columns_and_rows(sample_csv, tmp_path, alg):
    path, samples = sample_csv
    out = tmp_path / "out.csv"
    assert main(["fuse", str(path), "--algorithm", alg, "--frame", "Android", "-o", str(out)]) == 0
    rows = read(out)
    assert rows[0] == BASE + OFFS
    assert len(rows) - 1 == len(samples)
    assert rows[1][0] == "0" and all(c == "" for c in rows[1][1:])  # nothing before the first update
    first = next(i for i, r in enumerate(rows[1:]) if r[1] != "")
    assert first > 0
    for r in rows[1 + first:]:
        q = [float(c) for c in r[1:5]]
        assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-6)
        assert all(c != "" for c in r)
    assert float(rows[-1][0]) == pytest.approx(samples[-1].t_s)


def test_matches_the_library(sample_csv, tmp_path):
    path, samples = sample_csv
    out = tmp_path / "out.csv"
    assert main(["fuse", str(path), "-a", "ecompass", "-f", "win8", "-o", str(out)]) == 0
    rows = read(out)
    assert rows[0] == BASE
    est = make_estimator("ecompass", "Win8")
    # the CSV round trip rounds nothing away (repr floats), so the live path must agree closely
    from studio.sources import load_samples

    for s, r in zip(load_samples(path), rows[1:]):
        o = est.update(s)
        if o is None:
            assert r[1] == ""
        else:
            assert [float(c) for c in r[1:9]] == pytest.approx(
                list(o.quat_wxyz) + [o.roll_deg, o.pitch_deg, o.yaw_deg, o.compass_deg], abs=1e-6)


def test_stdout_and_altitude_columns(sample_csv, capsys):
    path, samples = sample_csv
    assert main(["fuse", str(path), "--algorithm", "altitude"]) == 0
    text = capsys.readouterr().out
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == BASE + ["altitude_m", "temperature_c"]
    assert len(rows) - 1 == len(samples)
    alt = float(rows[10][9])
    assert 100 < alt < 120  # 100000 Pa is about 110.9 m in the ISA
    assert float(rows[10][10]) == pytest.approx(21.5)


def test_nan_reading_is_counted_on_stderr(sample_csv, capsys):
    path, _ = sample_csv
    # the writer stored the NaN as "nan", which the CSV format reads as "no reading": not an error
    assert main(["fuse", str(path), "--algorithm", "tilt"]) == 0
    assert "dropped" not in capsys.readouterr().err
    text = path.read_text()
    assert ",nan," in text
    path.write_text(text.replace(",nan,", ",bogus,", 1))
    assert main(["fuse", str(path), "--algorithm", "tilt"]) == 0
    assert "dropped" in capsys.readouterr().err


def test_ned_output_is_the_android_one_mapped(sample_csv, tmp_path):
    path, _ = sample_csv
    a, n = tmp_path / "a.csv", tmp_path / "n.csv"
    assert main(["fuse", str(path), "-a", "kalman9", "-f", "Android", "-o", str(a)]) == 0
    assert main(["fuse", str(path), "-a", "kalman9", "-f", "NED", "-o", str(n)]) == 0
    ra, rn = read(a)[-1], read(n)[-1]
    w, x, y, z = (float(c) for c in ra[1:5])
    assert [float(c) for c in rn[1:5]] == pytest.approx([w, y, x, -z], abs=1e-9)
    bx, by, bz = (float(c) for c in ra[9:12])
    assert [float(c) for c in rn[9:12]] == pytest.approx([by, bx, -bz], abs=1e-9)


def test_errors_exit_2(tmp_path, capsys):
    p = tmp_path / "x.csv"
    p.write_text("t_s,accel_x_g,accel_y_g,accel_z_g\n0,0,0,1\n")
    assert main(["fuse", str(p), "--algorithm", "madgwick"]) == 2
    assert main(["fuse", str(p), "--algorithm", "tilt", "--frame", "ENU"]) == 2
    assert main(["fuse", str(tmp_path / "missing.csv"), "--algorithm", "tilt"]) == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("hello,world\n1,2\n")
    assert main(["fuse", str(bad), "--algorithm", "tilt"]) == 2
    err = capsys.readouterr().err
    assert err.count("studio: error:") == 4


def test_no_time_column_uses_the_nominal_rate(tmp_path):
    p = tmp_path / "notime.csv"
    p.write_text("gyro_x_dps,gyro_y_dps,gyro_z_dps\n" + "0,0,90\n" * 101)
    out = tmp_path / "o.csv"
    assert main(["fuse", str(p), "-a", "gyro", "-f", "Android", "-o", str(out)]) == 0
    rows = read(out)
    assert rows[1][0] == ""  # the input had no time
    # 100 steps of 10 ms at 90 °/s anticlockwise about up: the heading (Android yaw) is 270°
    assert float(rows[-1][7]) == pytest.approx(270.0, abs=1e-6)


# ---------------------------------------------------------------- the fast paths equal the per-row ones
def oracle_samples_to_arrays(samples, nominal_dt_s=0.01):
    """The per-sample conversion `studio fuse` used before the columnar reader (kept as the reference)."""
    n = len(samples)
    t_in = np.full(n, np.nan)
    t = np.full(n, np.nan)
    vecs = {k: np.full((n, 3), np.nan) for k in ("accel_g", "gyro_dps", "mag_ut")}
    pres = np.full(n, np.nan)
    temp = np.full(n, np.nan)
    prev = None
    for i, s in enumerate(samples):
        if s.t_s is None:
            cur = 0.0 if prev is None else prev + nominal_dt_s
        else:
            cur = s.t_s
            t_in[i] = s.t_s
        t[i] = cur
        if math.isfinite(cur):
            prev = cur
        for k, arr in vecs.items():
            v = getattr(s, k)
            if v is not None:
                arr[i] = v if all(math.isfinite(c) for c in v) else (math.inf, math.inf, math.inf)
        if s.pressure_pa is not None:
            pres[i] = s.pressure_pa if math.isfinite(s.pressure_pa) else math.inf
        if s.temperature_c is not None:
            temp[i] = s.temperature_c
    return t_in, t, vecs["accel_g"], vecs["gyro_dps"], vecs["mag_ut"], pres, temp


def oracle_write_table(out, header, table):
    """A row-by-row writer of the same numbers (Python's shortest round-trip repr), kept as the reference."""
    out.write(",".join(header) + "\n")
    for row in (table + 0.0).tolist():
        out.write(",".join(repr(v) if math.isfinite(v) else "" for v in row) + "\n")


def same_csv(got: str, want: str) -> bool:
    """The same header and, cell by cell, the same text or the same float (the writers spell numbers apart)."""
    g, w = got.splitlines(), want.splitlines()
    if len(g) != len(w) or g[:1] != w[:1]:
        return False
    for gl, wl in zip(g[1:], w[1:]):
        gc, wc = gl.split(","), wl.split(",")
        if len(gc) != len(wc):
            return False
        for x, y in zip(gc, wc):
            if x != y and (x == "" or y == "" or float(x) != float(y)):
                return False
    return True


def oracle_fuse_text(path, alg, frame):
    from studio.fusion.table import result_table
    from studio.sources import load_samples

    est = make_estimator(alg, frame)
    t_in, t, acc, gyr, mag, pres, temp = oracle_samples_to_arrays(load_samples(path))
    res = est.update_batch(t, acc, gyr, mag, pres, temp)
    header, table = result_table(t_in, res, est)
    buf = io.StringIO()
    oracle_write_table(buf, header, table)
    return buf.getvalue(), est.skipped


def test_table_text_reads_back_as_exactly_the_table():
    from studio.export.number_csv import write_table

    rng = np.random.default_rng(3)
    table = rng.normal(0, 1, (70_000, 4)) * 10.0 ** rng.integers(-300, 300, (70_000, 4))  # two chunks
    table[rng.random(table.shape) < 0.1] = np.nan
    table[5] = [math.inf, -math.inf, -0.0, 0.0]
    table[6] = [1e-300, 1e300, 123456789.5, -1.0000000005]
    table[7] = [5e-324, -1.7976931348623157e308, 0.1, 1234567890123.0]
    table[8] = [0.30000000000000004, 1e16, 1e-5, 2.0 ** 53 + 2]
    header = ("a", "b", "c", "d")
    new, old = io.StringIO(), io.StringIO()
    write_table(new, header, table)
    oracle_write_table(old, header, table)
    assert same_csv(new.getvalue(), old.getvalue())
    lines = new.getvalue().splitlines()
    assert lines[0] == "a,b,c,d" and len(lines) == 70_001
    assert lines[6] == ",,0,0"  # no value, no -0
    back = np.array([[float(c) if c else np.nan for c in line.split(",")] for line in lines[1:]])
    want = np.where(np.isfinite(table), table, np.nan)
    assert np.array_equal(back, want, equal_nan=True)  # every number round-trips exactly
    binary = io.BytesIO()
    write_table(binary, header, table)
    assert binary.getvalue().decode("ascii") == new.getvalue()
    empty = io.StringIO()
    write_table(empty, header, np.zeros((0, 4)))
    assert empty.getvalue() == "a,b,c,d\n"


def awkward_csv(path, n=1500, seed=2):
    """A studio CSV with everything the reader must get right: missing cells (hiding whole vectors),
    nan and unparseable cells, rows without time, a gap, time going backwards, columns shuffled."""
    d = synth(n / 100.0, rate_hz=100.0, seed=seed, rest_s=2.0)
    rng = np.random.default_rng(seed)
    names = ["mag_z_ut", "t_s", "accel_x_g", "accel_y_g", "accel_z_g", "gyro_x_dps", "gyro_y_dps",
             "gyro_z_dps", "mag_x_ut", "mag_y_ut", "temperature_c", "board", "pressure_pa"]
    lines = [",".join(names)]
    for i in range(n):
        t = float(d["t"][i]) + (3.0 if i > 900 else 0.0)  # a 3 s gap
        if i == 700:
            t -= 0.5  # backwards
        v = {"t_s": t, "board": "x"}
        for k, (c, arr) in enumerate((("accel", "acc"), ("gyro", "gyr"), ("mag", "mag"))):
            for j, ax in enumerate("xyz"):
                unit = ("g", "dps", "ut")[k]
                v[f"{c}_{ax}_{unit}"] = float(d[arr][i][j])
        v["pressure_pa"] = 100000.0 - i
        v["temperature_c"] = 21.5
        cells = [repr(v[c]) if isinstance(v[c], float) else v[c] for c in names]
        for j in range(len(names)):
            r = rng.random()
            if r < 0.03:
                cells[j] = ""
            elif r < 0.05:
                cells[j] = "nan"
            elif r < 0.06:
                cells[j] = rng.choice(["bogus", "inf", "-nan", "1e999"])
        if i % 97 == 0:
            cells[1] = ""  # no time: the nominal step from the previous one
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("alg,frame", [("kalman9", "NED"), ("kalman6", "Android"), ("tilt", "Win8"),
                                       ("altitude", "NED"), ("ecompass", "NED")])
def test_fuse_output_is_number_for_number_the_per_row_pipeline(tmp_path, capsys, alg, frame):
    path = awkward_csv(tmp_path / "in.csv")
    out = tmp_path / "out.csv"
    assert main(["fuse", str(path), "-a", alg, "-f", frame, "-o", str(out)]) == 0
    want, skipped = oracle_fuse_text(path, alg, frame)
    assert same_csv(out.read_text(), want)
    assert skipped > 0 and f"{skipped} non-finite readings dropped" in capsys.readouterr().err
    # the same text on stdout
    assert main(["fuse", str(path), "-a", alg, "-f", frame]) == 0
    assert capsys.readouterr().out == out.read_text()


def test_fusion_arrays_equal_the_per_sample_conversion(tmp_path):
    from studio.fusion.table import fusion_arrays, samples_to_arrays
    from studio.sources import load_sample_arrays, load_samples

    path = awkward_csv(tmp_path / "in.csv", n=600, seed=5)
    # rows without time at the very start, and after a non-finite time
    lines = path.read_text().splitlines()
    for i in (1, 2, 40):
        cells = lines[i].split(",")
        cells[1] = ""
        lines[i] = ",".join(cells)
    cells = lines[39].split(",")
    cells[1] = "bogus"
    lines[39] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    want = oracle_samples_to_arrays(load_samples(path))
    for got in (fusion_arrays(load_sample_arrays(path)), samples_to_arrays(load_samples(path))):
        for g, w in zip(got, want):
            assert np.array_equal(g, w, equal_nan=True)
    assert want[1][0] == 0.0 and want[1][1] == 0.01 and np.isnan(want[1][38])


def test_fuse_reads_a_recording(tmp_path):
    from tests.test_noise_cli import write_recording

    path = tmp_path / "r.sfr"
    write_recording(path, 4.0)
    out = tmp_path / "out.csv"
    assert main(["fuse", str(path), "-a", "kalman9", "-o", str(out)]) == 0
    want, _ = oracle_fuse_text(path, "kalman9", "NED")
    assert same_csv(out.read_text(), want)
    rows = read(out)
    assert rows[0] == BASE + OFFS and len(rows) > 300 and rows[-1][1] != ""


def test_a_failed_write_leaves_no_half_written_file(sample_csv, tmp_path, monkeypatch, capsys):
    from studio.export import number_csv

    path, _ = sample_csv
    out = tmp_path / "out.csv"

    def failing(out_stream, table, progress_task=None):
        out_stream.write(b"0,1,0,0,0\n")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(number_csv, "write_rows", failing)
    assert main(["fuse", str(path), "-a", "kalman9", "-o", str(out)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert not out.exists()


def test_a_failed_write_to_a_device_or_symlink_keeps_it(tmp_path):
    from studio.output_files import OutputFile

    target = tmp_path / "target.csv"
    target.write_text("kept")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    with pytest.raises(OSError):
        with OutputFile(link) as f:
            f.write("partial")
            raise OSError("disk full")
    assert link.is_symlink() and target.exists()
    with pytest.raises(OSError):
        with OutputFile("/dev/null", binary=True) as f:
            raise OSError("disk full")
    assert __import__("os").path.exists("/dev/null")


@pytest.mark.parametrize("was_enabled", [True, False])
def test_the_batch_run_leaves_the_garbage_collector_as_it_found_it(was_enabled):
    import gc

    d = synth(5.0, rate_hz=200.0, seed=1)
    (gc.enable if was_enabled else gc.disable)()
    try:
        make_estimator("kalman9", "NED").update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
        assert gc.isenabled() == was_enabled
    finally:
        gc.enable()
