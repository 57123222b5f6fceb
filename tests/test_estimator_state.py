"""Every 9-D algorithm that judges the field gives one frozen MagStatus, live and in batch, with a reason and since when."""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest

from studio.cli import main
from studio.estimator_state import Flags, KalmanState, MagStatus, ReferenceState
from studio.fusion import ReferenceParams, make_estimator
from tests.test_mag_status import _arrays, write_sample_csv
from tests.test_reference_algorithms import live, sim_arrays

TURN = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _magnet_scene(name: str):
    """(t, acc, gyr, mag, step row, a later row still disturbed, words of the reason, estimator params).

    kalman9: a still board, a magnet tripling the field from 5 s to 8 s; vqf: a tumbling board whose field
    grows by 60 % after 40 s (VQF learns a field only while the board turns); fusion: a still board whose
    field turns 90° about the vertical at 20 s (Fusion judges the heading it gives, not |B|).
    """
    if name == "kalman9":
        t, acc, gyr, mag, n1, n2 = _arrays()
        return t, acc, gyr, mag, n1, n1 + n2 - 1, "|B| is 144.0 µT", {}
    rate = {"params": ReferenceParams(sample_rate_hz=100.0)}
    if name == "vqf":
        t, acc, gyr, mag, _ = sim_arrays(50.0, profile="clean")
        mag[4000:] *= 1.6
        return t, acc, gyr, mag, 4000, 4900, "VQF detected a magnetic disturbance", rate
    t, acc, gyr, mag, _ = sim_arrays(30.0, profile="still")
    mag[2000:] = mag[2000:] @ TURN.T
    return t, acc, gyr, mag, 2000, 2400, "Fusion ignores the magnetometer", rate


@pytest.mark.parametrize("name", ["kalman9", "vqf", "fusion"])
def test_a_field_step_is_one_typed_value_with_a_reason_and_since_when(name):
    t, acc, gyr, mag, first, last, words, kw = _magnet_scene(name)
    _, _, outs = live(make_estimator(name, "NED", **kw), t, acc, gyr, mag)
    # the libraries need a few samples to see the step (VQF low-passes |B| and dip): judged from 5 rows on
    before, during, end = outs[first - 20], outs[first + 5:last + 1], outs[last]
    for o in (before, end):
        assert isinstance(o.mag_status, MagStatus) and isinstance(o.flags, Flags)
    with pytest.raises(dataclasses.FrozenInstanceError):
        end.mag_status.disturbed = False  # a value, not a dict to scribble on
    assert not before.mag_status.disturbed and before.mag_status.reason == "" and before.mag_status.since_s is None
    assert all(o.mag_status.disturbed for o in during)
    assert words in end.mag_status.reason
    # one start time through the disturbance, within a few samples of the step; its age grows with time
    since = {o.mag_status.since_s for o in during}
    assert len(since) == 1 and -0.03 <= since.pop() - t[first] <= 0.05  # kalman9: its fusion period's start
    age = np.array([o.mag_status.disturbed_s for o in during])
    assert np.all(np.diff(age) >= 0) and age[-1] - age[0] == pytest.approx(t[last] - t[first + 5], abs=0.03)
    assert end.mag_status.field_ut > 0 and np.isfinite(end.mag_status.dip_deg)


@pytest.mark.parametrize("name", ["kalman9", "vqf", "fusion"])
def test_the_batch_columns_are_the_live_values_row_for_row(name):
    t, acc, gyr, mag, first, last, _, kw = _magnet_scene(name)
    _, _, outs = live(make_estimator(name, "NED", **kw), t, acc, gyr, mag)
    res = make_estimator(name, "NED", **kw).update_batch(t, acc, gyr, mag)
    cols = res.mag_status
    assert res.columns["mag_disturbed"] is cols.disturbed  # one array, not two spellings
    rows = [i for i, o in enumerate(outs) if o is not None]
    np.testing.assert_array_equal(cols.disturbed[rows], [float(outs[i].mag_status.disturbed) for i in rows])
    np.testing.assert_array_equal(cols.since_s[rows], [np.nan if outs[i].mag_status.since_s is None
                                                       else outs[i].mag_status.since_s for i in rows])
    assert list(cols.reason[rows]) == [outs[i].mag_status.reason for i in rows]
    assert cols.reason[last] and cols.reason[first - 20] == ""


def test_the_algorithms_without_a_field_judgement_keep_none_and_say_what_they_have():
    t, acc, gyr, mag, _, _, _, _ = _magnet_scene("kalman9")
    for name in ("kalman6", "vqf6d", "fusion6d", "ecompass", "tilt"):
        _, _, outs = live(make_estimator(name, "NED"), t[:300], acc[:300], gyr[:300], mag[:300])
        o = outs[-1]
        assert o.mag_status is None, name
        assert make_estimator(name, "NED").update_batch(t[:300], acc[:300], gyr[:300], mag[:300]).mag_status is None
    k6 = live(make_estimator("kalman6", "NED"), t[:300], acc[:300], gyr[:300], None)[2][-1]
    assert isinstance(k6.kalman, KalmanState) and k6.kalman.refused_steps == 0 and k6.gyro_offset_dps is not None
    v6 = live(make_estimator("vqf6d", "NED"), t[:300], acc[:300], gyr[:300], None)[2][-1]
    assert isinstance(v6.reference, ReferenceState) and v6.reference.sample_rate_hz == pytest.approx(100.0)
    e = live(make_estimator("ecompass", "NED"), t[:300], acc[:300], gyr[:300], mag[:300])[2][-1]
    assert e.ecompass.field_ut == pytest.approx(48.0, rel=1e-6) and e.ecompass.delta_deg == pytest.approx(65.0, abs=1e-6)


@pytest.mark.parametrize("name", ["kalman9", "vqf", "fusion"])
def test_fuse_mag_status_carries_the_reason_and_since_when(tmp_path, name):
    t, acc, gyr, mag, first, last, words, _ = _magnet_scene(name)
    src = tmp_path / "in.csv"
    write_sample_csv(src, t, acc, gyr, mag)
    out = tmp_path / "out.csv"
    assert main(["fuse", str(src), "-a", name, "--mag-status", "-o", str(out)]) == 0
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows[last]["mag_disturbed"] == "1" and words in rows[last]["mag_disturbed_reason"]
    assert -0.03 <= float(rows[last]["mag_disturbed_since_s"]) - t[first] <= 0.05
    assert rows[first - 20]["mag_disturbed"] == "0"
    assert rows[first - 20]["mag_disturbed_reason"] == "" and rows[first - 20]["mag_disturbed_since_s"] == ""


def test_the_csv_export_carries_the_reason_and_since_when_for_each_algorithm(tmp_path):
    import io

    from studio.export.csv_export import export_csv
    from tests.test_export_rrd import _magnet_session

    session, (t, _, _, _, n1, n2) = _magnet_session(tmp_path)
    out = io.StringIO()
    export_csv(session, out, ["kalman9", "fusion"], "NED", mag_status=True)
    rows = list(csv.DictReader(io.StringIO(out.getvalue())))
    header = list(rows[0])
    # each algorithm's three columns, the flag last among them as in `studio fuse`; the marker column stays last
    k9 = header.index("kalman9_mag_disturbed_since_s")
    assert header[k9:k9 + 3] == ["kalman9_mag_disturbed_since_s", "kalman9_mag_disturbed_reason", "kalman9_mag_disturbed"]
    assert "fusion_mag_disturbed_reason" in header and header[-1] == "marker"
    held, clean = rows[n1 + n2 - 1], rows[n1 - 1]
    assert held["kalman9_mag_disturbed"] == "1" and "|B| is 144.0 µT" in held["kalman9_mag_disturbed_reason"]
    assert abs(float(held["kalman9_mag_disturbed_since_s"]) - t[n1]) <= 0.026
    assert clean["kalman9_mag_disturbed"] == "0" and clean["kalman9_mag_disturbed_reason"] == ""
    assert clean["kalman9_mag_disturbed_since_s"] == ""
    assert float(held["kalman9_qw"]) == pytest.approx(float(clean["kalman9_qw"]), abs=0.01)  # columns stay aligned
