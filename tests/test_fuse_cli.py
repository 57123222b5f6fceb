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


@pytest.mark.parametrize("alg", ["kalman9", "Q6AG"])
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
