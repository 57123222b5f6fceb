"""Damaged recordings: cut at any byte or corrupted inside, an export keeps every intact sample and says where it stopped."""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from studio import recording
from studio.cli import main
from studio.device import decoder_for
from studio.export import load_session
from studio.export.rerun_export import column_array, read_rrd
from studio.samples import Sample
from tests.test_export_csv import make_recording, samples_of


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """A clean native recording with many small records, its bytes, and its records' spans."""
    path = make_recording(tmp_path_factory.mktemp("rec") / "full.sfr", reads=60, read_bytes=200)
    data = path.read_bytes()
    records = [(r.offset, r.offset + recording._HEAD.size + len(r.payload) + recording._CRC.size, r.kind, r.payload)
               for r in recording.iter_records(path)]
    return path, data, records


def expected_samples(records, keep) -> list[Sample]:
    """An independent decode of the data records selected by `keep(start, end)`, joined in order."""
    payload = b"".join(p for start, end, kind, p in records if kind == recording.DATA and keep(start, end))
    return [s for s in decoder_for("native").feed(payload) if isinstance(s, Sample)]


def export_rows(path, out, capsys) -> tuple[int, list[list[str]], str]:
    rc = main(["export", str(path), "--to", "csv", "-o", str(out)])
    err = capsys.readouterr().err
    if rc != 0:
        return rc, [], err
    with open(out, newline="") as f:
        return rc, list(csv.reader(f))[1:], err


def check_cut(tmp_path, capsys, full, cut: int) -> None:
    path, data, records = full
    damaged = tmp_path / f"cut{cut}.sfr"
    damaged.write_bytes(data[:cut])
    expect = expected_samples(records, lambda start, end: end <= cut)
    rc, rows, err = export_rows(damaged, tmp_path / f"cut{cut}.csv", capsys)
    if not expect:
        assert rc == 2 and "no samples" in err and err.count("\n") == 1
        return
    assert rc == 0
    assert len(rows) == len(expect)
    for s, row in zip(expect, rows):
        assert float(row[0]) == s.t_s and tuple(float(v) for v in row[1:4]) == s.accel_g
    last_end = max(end for start, end, kind, p in records if end <= cut)
    if cut < len(data):
        m = re.search(r"up to byte (\d+) of (\d+)", err)
        assert m and int(m.group(1)) == last_end and int(m.group(2)) == cut, err
        assert "no closing record" in err
    else:
        assert "up to byte" not in err


def test_cuts_at_every_record_boundary_and_inside_the_header(tmp_path, capsys, full):
    _, data, records = full
    cuts = {0, 1, 5, 8, 9, 20, len(data)}
    for start, end, _, _ in records[:6] + records[-4:]:
        cuts |= {start, start + 1, end - 1, end}
    for cut in sorted(c for c in cuts if 0 <= c <= len(data)):
        check_cut(tmp_path, capsys, full, cut)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_a_cut_at_any_byte_exports_everything_before_it(tmp_path, capsys, full, data):
    cut = data.draw(st.integers(min_value=0, max_value=len(full[1])))
    check_cut(tmp_path, capsys, full, cut)


def test_damage_in_the_middle_costs_only_that_record(tmp_path, capsys, full):
    path, data, records = full
    data_records = [r for r in records if r[2] == recording.DATA]
    start, end, _, _ = data_records[len(data_records) // 2]
    broken = bytearray(data)
    broken[start + 20] ^= 0xFF  # inside the payload: the CRC fails
    damaged = tmp_path / "mid.sfr"
    damaged.write_bytes(bytes(broken))
    expect = expected_samples(records, lambda s, e: s != start)
    rc, rows, err = export_rows(damaged, tmp_path / "mid.csv", capsys)
    assert rc == 0 and len(rows) == len(expect)
    # the samples around the lost record are the independent decode's, in order
    assert [float(r[0]) for r in rows] == [s.t_s for s in expect]
    assert f"damaged bytes at byte {start}" in err
    assert f"up to byte {len(data)} of {len(data)}" in err
    assert "no closing record" not in err
    full_samples = samples_of(path)
    assert len(rows) < len(full_samples)


def test_rrd_export_of_a_cut_recording_logs_where_it_stopped(tmp_path, capsys, full):
    path, data, records = full
    cut = records[len(records) // 2][1] + 7
    damaged = tmp_path / "cut.sfr"
    damaged.write_bytes(data[:cut])
    out = tmp_path / "cut.rrd"
    assert main(["export", str(damaged), "--to", "rrd", "-o", str(out), "-a", "kalman9"]) == 0
    err = capsys.readouterr().err
    rrd = read_rrd(out)
    expect = expected_samples(records, lambda s, e: e <= cut)
    assert len(column_array(rrd["/imu/accel_g"], "Scalars:scalars", 3)) == len(expect)
    log = [t for rb in rrd["/log"] for v in rb.column("TextLog:text").to_pylist() for t in v]
    assert any(f"up to byte {records[len(records) // 2][1]} of {cut}" in t for t in log)
    assert "no closing record" in err


def test_session_report_fields(tmp_path, full):
    path, data, records = full
    clean = load_session(path)
    assert not clean.damaged and clean.damage_summary() is None and clean.intact_end == len(data)
    damaged = tmp_path / "c.sfr"
    damaged.write_bytes(data[:-3])
    s = load_session(damaged)
    assert s.damaged and s.report is not None and not s.report.clean_end
    assert s.intact_end == records[-2][1]
    assert len(s) == len(clean)  # only the closing record was lost
    np.testing.assert_array_equal(s.raw["accel_g"], clean.raw["accel_g"])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.integers(min_value=0), st.integers(min_value=1, max_value=255)), min_size=1,
                max_size=8))
def test_random_corruption_never_crashes(tmp_path, full, flips):
    path, data, records = full
    broken = bytearray(data)
    for pos, xor in flips:
        broken[pos % len(broken)] ^= xor
    damaged = tmp_path / "fuzz.sfr"
    damaged.write_bytes(bytes(broken))
    session = load_session(damaged)
    assert len(session) <= len(samples_of(path)) + 2  # a flipped byte may split no more than one sample
    for k in ("accel_g", "gyro_dps", "mag_ut"):  # missing readings are NaN rows, present ones are numbers
        assert np.isfinite(session.raw[k][session.present[k]]).all()
        assert np.isnan(session.raw[k][~session.present[k]]).all()
    if session.is_recording:
        assert session.damaged or bytes(broken) == data
