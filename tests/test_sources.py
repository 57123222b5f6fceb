"""studio.sources: the columnar CSV reader means exactly what the per-row one means, on any input."""

from __future__ import annotations

import csv
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from studio.samples import Sample
from studio.sources import (SAMPLE_COLUMNS, SampleArrays, SourceError, iter_csv_samples, load_csv_arrays,
                            load_sample_arrays, load_samples, write_csv_samples)


def same(a, b) -> bool:
    """Equality of floats, tuples and Samples where NaN equals NaN (and -0.0 differs from 0.0)."""
    if isinstance(a, Sample) and isinstance(b, Sample):
        return all(same(getattr(a, f), getattr(b, f)) for f in
                   ("t_s", "accel_g", "gyro_dps", "mag_ut", "pressure_pa", "temperature_c"))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
    return a is None and b is None


def per_row(path: Path):
    """What the per-row reader gives for the file: its samples, or the exception type it raises."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            return list(iter_csv_samples(f))
    except Exception as e:  # noqa: BLE001 - the exception type is the expected outcome
        return type(e)


def columnar(path: Path):
    try:
        return load_csv_arrays(path).samples()
    except Exception as e:  # noqa: BLE001
        return type(e)


def assert_same_reading(path: Path) -> None:
    want, got = per_row(path), columnar(path)
    if isinstance(want, type):
        assert got is want
        return
    assert not isinstance(got, type), got
    assert len(got) == len(want)
    for i, (g, w) in enumerate(zip(got, want)):
        assert same(g, w), (i, g, w)


def assert_same_bytes_reading(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "in.csv"
        path.write_bytes(data)
        assert_same_reading(path)


CELLS = st.one_of(
    st.sampled_from(["", "nan", "NaN", " nan ", "-nan", "+nan", "inf", "-inf", "Infinity", "1.5", "-0.0", "0",
                     "1e400", "-1e-400", "1_0", "bogus", " 2 ", "\t3", "0x10", "1e", ".5", "5.", "+.5e-3",
                     "nan(1)", "\x1c1", "١٢", '"1.5"', '"1,5"', '"a""b"', "  ", "e5", "-", "."]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(width=32).map(lambda v: f"{v:.6g}"),
)
NAMES = st.sampled_from(list(SAMPLE_COLUMNS) + [" t_s", "accel_x_g ", "board", "host_t_s", ""])


@st.composite
def csv_files(draw) -> bytes:
    header = draw(st.lists(NAMES, min_size=1, max_size=8))
    nrows = draw(st.integers(0, 12))
    lines = [",".join(header)]
    for _ in range(nrows):
        # mostly full rows; sometimes short, long or blank ones, which csv.DictReader fills or skips
        width = draw(st.sampled_from([len(header)] * 6 + [0, max(0, len(header) - 1), len(header) + 1]))
        lines.append(",".join(draw(st.lists(CELLS, min_size=width, max_size=width))))
    newline = draw(st.sampled_from(["\n", "\r\n", "\r\n", "mixed", "\r"]))
    if newline == "mixed":
        text = "".join(line + draw(st.sampled_from(["\n", "\r\n"])) for line in lines)
    else:
        text = newline.join(lines) + draw(st.sampled_from([newline, ""]))
    return text.encode("utf-8")


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(csv_files())
def test_columnar_reader_equals_the_per_row_reader(data):
    assert_same_bytes_reading(data)


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=200))
def test_garbage_after_a_header_reads_the_same_or_fails_the_same(tail):
    assert_same_bytes_reading(b"t_s,accel_x_g,accel_y_g,accel_z_g\n" + tail)


def random_samples(n: int, seed: int) -> list[Sample]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        def vec(p_missing):
            if rng.random() < p_missing:
                return None
            v = tuple(float(x) for x in rng.normal(0, 30, 3))
            return (math.nan, v[1], v[2]) if rng.random() < 0.05 else v
        t = None if rng.random() < 0.05 else float(i * 0.005 + rng.normal(0, 1e-4))
        out.append(Sample(t_s=t, accel_g=vec(0.1), gyro_dps=vec(0.1), mag_ut=vec(0.5),
                          pressure_pa=None if i % 3 else float(100000 + rng.normal()),
                          temperature_c=math.nan if i % 7 == 0 else 20.0 + i * 1e-3))
    return out


def test_a_written_csv_reads_back_on_the_fast_path_as_load_samples_does(tmp_path):
    samples = random_samples(3000, seed=1)
    path = tmp_path / "w.csv"
    with open(path, "w", newline="") as f:
        write_csv_samples(samples, f)
    assert b"\r\n" in path.read_bytes()  # csv.writer's line ends: the case the plain reader splits as is
    arrays = load_sample_arrays(path)
    assert len(arrays) == len(samples)
    loaded = load_samples(path)
    assert all(same(a, b) for a, b in zip(arrays.samples(), loaded))
    # the stored NaN ("nan") is "no reading", as DESIGN.md says; a missing vector cell hides the vector
    assert not arrays.present["temperature_c"][0] and arrays.present["temperature_c"][1]
    assert np.isnan(arrays.accel_g[~arrays.present["accel_g"]]).all()


def test_cells_meaning(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("gyro_z_dps,t_s,gyro_x_dps,gyro_y_dps,extra\n"
                    "3,0.5,1,2,x\n"
                    ",1.0,1,2,y\n"
                    "3,bogus,1,nan,z\n"
                    "3,1.5,-nan,2,w\n")
    a = load_csv_arrays(path)
    assert a.present["t_s"].tolist() == [True, True, True, True]
    assert a.t_s[0] == 0.5 and math.isnan(a.t_s[2])  # unparseable: present, NaN (counted downstream)
    assert a.present["gyro_dps"].tolist() == [True, False, False, True]
    assert a.gyro_dps[0].tolist() == [1.0, 2.0, 3.0]
    assert math.isnan(a.gyro_dps[3, 0]) and a.gyro_dps[3, 1:].tolist() == [2.0, 3.0]
    assert not a.present["accel_g"].any() and not a.present["pressure_pa"].any()


def test_errors(tmp_path):
    with pytest.raises(SourceError, match="no such file"):
        load_sample_arrays(tmp_path / "nope.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("hello,world\n1,2\n")
    with pytest.raises(SourceError, match="no studio CSV columns"):
        load_csv_arrays(bad)
    empty = tmp_path / "e.csv"
    empty.write_text("t_s,mag_x_ut\n")
    assert len(load_csv_arrays(empty)) == 0


def test_from_samples_round_trips():
    samples = random_samples(500, seed=4)
    back = SampleArrays.from_samples(samples).samples()
    assert all(same(a, b) for a, b in zip(back, samples)) and len(back) == len(samples)
    assert len(SampleArrays.from_samples([])) == 0


def test_a_recording_reads_as_load_samples_does(tmp_path):
    from tests.test_noise_cli import write_recording

    path = tmp_path / "r.sfr"
    write_recording(path, 3.0)
    arrays = load_sample_arrays(path)
    samples = load_samples(path)
    assert len(arrays) == len(samples) > 200
    assert all(same(a, b) for a, b in zip(arrays.samples(), samples))


def test_long_cells_are_left_to_the_csv_module(tmp_path):
    # the csv module refuses fields over its limit: the columnar reader must not read them either
    path = tmp_path / "long.csv"
    path.write_text("t_s\n" + "1" * 200_000 + "\n")
    assert per_row(path) is csv.Error
    assert columnar(path) is csv.Error


NUMBER_CELLS = st.one_of(
    st.sampled_from(["", "", "0", "-0.0", "1e400", "-1e-400", "inf", "-Infinity", ".5", "5.", "+.5e-3", " 2 ",
                     "\t3", "00012", "1E5", "nan", "-nan", "1_0", "1e", "-", "."]),
    st.floats(allow_nan=False, allow_infinity=True).map(repr),
    st.floats(width=32, allow_nan=False).map(lambda v: f"{v:.6g}"),
)


PLAIN_NUMBER = re.compile(r"[ \t]*([+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf|infinity|Infinity))[ \t]*")


@st.composite
def number_csv_files(draw) -> bytes:
    """Studio CSVs of numbers and empty cells, with now and then a cell pyarrow must leave to the csv module."""
    header = draw(st.lists(st.sampled_from(list(SAMPLE_COLUMNS) + ["board", " t_s"]), min_size=1, max_size=8))
    rows = draw(st.lists(st.lists(NUMBER_CELLS, min_size=len(header), max_size=len(header)), max_size=15))
    newline = draw(st.sampled_from(["\n", "\r\n"]))
    return newline.join([",".join(header)] + [",".join(r) for r in rows]).encode() + newline.encode()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(number_csv_files())
def test_the_pyarrow_fast_path_means_what_the_csv_module_means(data):
    from studio.sources import _arrow_columns

    assert_same_bytes_reading(data)
    lines = data.decode().splitlines()
    if not {n.strip() for n in lines[0].split(",")} & set(SAMPLE_COLUMNS):
        return  # both readers refuse the header (checked above)
    cells = [c for line in lines[1:] for c in line.split(",")]
    if all(c == "" or PLAIN_NUMBER.fullmatch(c) for c in cells):
        assert _arrow_columns(data) is not None  # plain numbers and empty cells: pyarrow reads them itself


def test_a_studio_csv_is_read_by_pyarrow(tmp_path):
    from studio.sources import _arrow_columns

    def finite(v):
        return v if v is None or not any(map(math.isnan, v)) else None

    samples = [Sample(t_s=s.t_s, accel_g=finite(s.accel_g), gyro_dps=finite(s.gyro_dps), mag_ut=finite(s.mag_ut),
                      pressure_pa=s.pressure_pa,
                      temperature_c=None if math.isnan(s.temperature_c) else s.temperature_c)
               for s in random_samples(2000, seed=2)]
    path = tmp_path / "w.csv"
    with open(path, "w", newline="") as f:
        write_csv_samples(samples, f)
    fast = _arrow_columns(path.read_bytes())
    assert fast is not None and fast[0] == len(samples)
    assert all(same(a, b) for a, b in zip(load_csv_arrays(path).samples(), samples))
    # a NaN cell leaves the file to the csv module, which tells "nan" (no reading) from "-nan" (bad)
    path.write_bytes(path.read_bytes() + b"-nan" + b"," * (len(SAMPLE_COLUMNS) - 1)
                     + b"\r\n")
    assert _arrow_columns(path.read_bytes()) is None
    assert math.isnan(load_csv_arrays(path).t_s[-1]) and load_csv_arrays(path).present["t_s"][-1]


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
@pytest.mark.parametrize("extra", [-1, 0, 1])
def test_a_cell_at_the_csv_field_limit_reads_as_the_csv_module_reads_it(tmp_path, newline, extra):
    path = tmp_path / "edge.csv"
    path.write_text("t_s" + newline + "1" * (csv.field_size_limit() + extra) + newline, newline="")
    assert_same_reading(path)
    assert (per_row(path) is csv.Error) == (extra > 0)
