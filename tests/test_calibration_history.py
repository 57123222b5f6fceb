"""The calibration history: appending (studio/calibration/store.py), old files, drift figures
(studio/calibration/history.py), `studio calibrations` and `studio magcal --save`.

Drift oracles are hand-made histories whose answers are worked out in the docstrings.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from studio.calibration import history, store
from studio.calibration.history import DriftParams, SavedCalibration, drift, previous_change
from studio.calibration.magnetic import MagCalibration
from studio.cli import main
from tests.magdata import sim_readings, write_csv

EYE = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
ENTRY_KEYS = {"saved_at", "model", "hard_iron_ut", "soft_iron_inv", "field_ut", "inclination_deg", "fit_error_pct",
              "gaps_pct", "variance_pct", "wobble_pct", "points_used", "created_utc"}


def cal(v, fit=2.0, created=""):
    return MagCalibration(10, tuple(float(c) for c in v), EYE, 48.0, fit, 10.0, 2.0, 1.5, 64.0, 400, created)


def saved(day: float | None, v) -> SavedCalibration:
    """A calibration saved `day` days after 2025-03-01T00:00:00Z (None: no time)."""
    if day is None:
        return SavedCalibration(None, cal(v))
    seconds = round(day * 86400)
    d, rest = divmod(seconds, 86400)
    h, rest = divmod(rest, 3600)
    m, s = divmod(rest, 60)
    return SavedCalibration(f"2025-03-{1 + d:02d}T{h:02d}:{m:02d}:{s:02d}Z", cal(v))


# --- the store ---------------------------------------------------------------------------------------------

def test_every_save_is_appended_in_order_past_the_old_limit_of_20(tmp_path):
    for i in range(25):
        store.save_magnetic("b1", cal((i, 0, 0), created=f"2025-01-01T00:00:{i:02d}Z"), tmp_path)
    cals, err = history.board_calibrations("b1", tmp_path)
    assert err is None and len(cals) == 25
    assert [c.calibration.hard_iron_ut[0] for c in cals] == [float(i) for i in range(25)]  # oldest first
    assert all(history.parse_time(c.saved_at) is not None for c in cals)
    loaded, _ = store.load_magnetic("b1", tmp_path)
    assert loaded == cals[-1].calibration  # the newest is the one in use
    assert len(store.magnetic_history("b1", tmp_path)) == 24  # earlier ones


def test_saving_the_same_calibration_twice_records_it_once(tmp_path):
    c = cal((1, 2, 3), created="2025-01-01T00:00:00Z")
    store.save_magnetic("b2", c, tmp_path)
    store.save_magnetic("b2", c, tmp_path)
    store.save_magnetic("b2", cal((1, 2, 4)), tmp_path)
    cals, _ = history.board_calibrations("b2", tmp_path)
    assert [x.calibration.hard_iron_ut for x in cals] == [(1.0, 2.0, 3.0), (1.0, 2.0, 4.0)]


def old_file_entry(v, saved_utc):
    """An entry as the store wrote it before this change: to_json + units + saved_utc, no saved_at."""
    obj = cal(v).to_json()
    obj["units"] = {"hard_iron_ut": "µT"}
    obj["saved_utc"] = saved_utc
    return obj


def test_files_written_by_the_previous_version_load_and_keep_growing(tmp_path):
    doc = {"format": "sensor-fusion-studio calibration", "version": 1, "board": "old/board",
           "sections": {"accel": {"current": {"offset_g": [0, 0, 0.01]}, "history": []},
                        "magnetic": {"current": old_file_entry((3, 0, 0), "2025-02-03T00:00:00Z"),
                                     "history": [old_file_entry((1, 0, 0), "2025-02-01T00:00:00Z"),
                                                 old_file_entry((2, 0, 0), "2025-02-02T00:00:00Z")]}}}
    path = store.board_file("old/board", tmp_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc), encoding="utf-8")
    cals, err = history.board_calibrations("old/board", tmp_path)
    assert err is None
    assert [c.saved_at for c in cals] == ["2025-02-01T00:00:00Z", "2025-02-02T00:00:00Z", "2025-02-03T00:00:00Z"]
    assert drift(cals).hard_iron_ut_per_day == pytest.approx(1.0)  # 1 µT a day, exactly
    store.save_magnetic("old/board", cal((4, 0, 0)), tmp_path)
    cals, _ = history.board_calibrations("old/board", tmp_path)
    assert [c.calibration.hard_iron_ut[0] for c in cals] == [1.0, 2.0, 3.0, 4.0]
    assert store.load_section("old/board", "accel", tmp_path)[0]["offset_g"] == [0, 0, 0.01]
    again = json.loads(path.read_text(encoding="utf-8"))
    assert again["sections"]["magnetic"]["current"]["saved_at"] == again["sections"]["magnetic"]["current"]["saved_utc"]


def test_malformed_entries_are_left_out(tmp_path):
    store.save_magnetic("b3", cal((1, 0, 0)), tmp_path)
    path = store.board_file("b3", tmp_path)
    doc = json.loads(path.read_text())
    doc["sections"]["magnetic"]["history"] = [{"model": 10}, "text", old_file_entry((0, 0, 0), "not a time")]
    path.write_text(json.dumps(doc))
    cals, err = history.board_calibrations("b3", tmp_path)
    assert err is None and [c.calibration.hard_iron_ut[0] for c in cals] == [0.0, 1.0]
    assert cals[0].saved_at == "not a time" and history.parse_time(cals[0].saved_at) is None


# --- drift ---------------------------------------------------------------------------------------------------

def test_drift_of_a_steady_walk():
    """V = (2·day, 0, 0) at days 0..4: |V − V_first| = 2·day, slope 2 µT/day; every step is 2 µT."""
    d = drift([saved(day, (2 * day, 0, 0)) for day in range(5)])
    assert d.hard_iron_ut_per_day == pytest.approx(2.0) and d.max_step_ut == pytest.approx(2.0)


def test_drift_is_a_least_squares_slope_not_the_end_to_end_rate():
    """Days 0, 1, 3 with V = 0, (3,0,0), (0,3,0): |V − V_first| = 0, 3, 3.

    Least squares: t̄ = 4/3, ȳ = 2, Σ(t−t̄)(y−ȳ) = 4, Σ(t−t̄)² = 42/9, slope = 6/7 (end to end: 1).
    Steps: 3 and |(−3, 3, 0)| = √18, so max_step = √18.
    """
    d = drift([saved(0, (0, 0, 0)), saved(1, (3, 0, 0)), saved(3, (0, 3, 0))])
    assert d.hard_iron_ut_per_day == pytest.approx(6.0 / 7.0)
    assert d.max_step_ut == pytest.approx(math.sqrt(18.0))


def test_drift_without_enough_history_or_time():
    assert drift([]).to_json() == {"hard_iron_ut_per_day": None, "max_step_ut": None}
    assert drift([saved(0, (1, 2, 3))]).to_json() == {"hard_iron_ut_per_day": None, "max_step_ut": None}
    close = drift([saved(0, (0, 0, 0)), saved(30 / 86400, (0, 4, 3))])  # 30 s apart
    assert close.hard_iron_ut_per_day is None and close.max_step_ut == pytest.approx(5.0)
    assert drift([saved(0, (0, 0, 0)), saved(30 / 86400, (0, 4, 3))],
                 DriftParams(min_span_s=10)).hard_iron_ut_per_day == pytest.approx(5.0 * 86400 / 30)
    untimed = drift([saved(None, (0, 0, 0)), saved(0, (1, 0, 0)), saved(2, (2, 0, 0))])
    assert untimed.max_step_ut == pytest.approx(1.0) and untimed.hard_iron_ut_per_day == pytest.approx(0.5)


def test_previous_change_for_the_page():
    hist = [saved(0, (10, 0, 0)), saved(1, (10, 3.2, 0))]
    ch = previous_change(hist)
    assert ch.step_ut == pytest.approx(3.2) and ch.warning is False and ch.limit_ut == 5.0
    assert ch.message == "V moved 3.2 µT since the last calibration (saved 2025-03-01T00:00:00Z)."
    big = previous_change(hist, new=cal((10, 3.2, 12)))  # not saved yet: against the last saved one
    assert big.step_ut == pytest.approx(12.0) and big.warning is True and big.delta_ut == pytest.approx((0, 0, 12))
    assert big.message.startswith("V moved 12.0 µT since the last calibration (saved 2025-03-02T00:00:00Z), more "
                                  "than 5 µT")
    same = previous_change(hist, new=hist[-1].calibration)  # already saved: against the one before
    assert same.step_ut == pytest.approx(3.2)
    assert previous_change(hist[:1]) is None and previous_change([], new=cal((0, 0, 0))) is None
    assert previous_change(hist, params=DriftParams(max_step_ut=3.0)).warning is True


# --- the CLI -------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("hist")
    one = write_csv(d / "one.csv", *sim_readings("tumble", 60.0, seed=1))
    t, a, m = sim_readings("tumble", 60.0, seed=4)
    moved = write_csv(d / "moved.csv", t, a, m + np.array([6.0, 0.0, -2.0]))  # a magnet moved: V shifts
    still = write_csv(d / "still.csv", *sim_readings("still", 10.0, seed=1))
    return one, moved, still


def _run(capsys, *argv):
    code = main([*map(str, argv)])
    c = capsys.readouterr()
    return code, c.out, c.err


def test_save_then_list_the_board(recordings, tmp_path, monkeypatch, capsys):
    one, moved, still = recordings
    monkeypatch.setenv("STUDIO_CAL_DIR", str(tmp_path / "cals"))
    code, out, err = _run(capsys, "magcal", one, "--json", "--save", "bench/1")
    first = json.loads(out)
    assert code == 0 and first["accepted"] and str(tmp_path / "cals" / "bench%2F1.json") in err
    code, out, err = _run(capsys, "magcal", moved, "--save", "bench/1")
    assert code == 0 and "saved the" in out and "V moved" in out and "more than 5 µT" in out
    code, out, _ = _run(capsys, "magcal", moved, "--json")
    second = json.loads(out)
    code, out, _ = _run(capsys, "calibrations", "--board", "bench/1", "--json")
    obj = json.loads(out)
    assert code == 0 and set(obj) == {"boards"} and len(obj["boards"]) == 1
    board = obj["boards"][0]
    assert set(board) == {"board", "calibrations", "drift"} and board["board"] == "bench/1"
    assert [set(c) for c in board["calibrations"]] == [ENTRY_KEYS, ENTRY_KEYS]
    assert [c["hard_iron_ut"] for c in board["calibrations"]] == [first["hard_iron_ut"], second["hard_iron_ut"]]
    assert board["calibrations"][0]["soft_iron_inv"] == first["soft_iron_inv"]
    assert board["calibrations"][1]["inclination_deg"] == pytest.approx(65.0, abs=3.0)  # the simulator's dip
    step = float(np.linalg.norm(np.subtract(second["hard_iron_ut"], first["hard_iron_ut"])))
    assert step == pytest.approx(math.hypot(6.0, 2.0), abs=0.5)  # the shift put into the recording
    assert set(board["drift"]) == {"hard_iron_ut_per_day", "max_step_ut"}
    assert board["drift"]["max_step_ut"] == pytest.approx(step, abs=1e-9)
    assert board["drift"]["hard_iron_ut_per_day"] is None  # saved seconds apart
    code, out, _ = _run(capsys, "calibrations")
    assert code == 0 and "board bench/1" in out and "2 magnetic calibrations" in out and "warning: V moved" in out


def test_save_without_an_accepted_fit_saves_nothing(recordings, tmp_path, monkeypatch, capsys):
    _, _, still = recordings
    monkeypatch.setenv("STUDIO_CAL_DIR", str(tmp_path))
    code, out, err = _run(capsys, "magcal", still, "--save", "b")
    assert code == 0 and "nothing saved for board b" in err and not store.board_file("b").exists()


def test_calibrations_lists_every_board_and_survives_a_bad_file(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("STUDIO_CAL_DIR", str(tmp_path))
    code, out, _ = _run(capsys, "calibrations", "--json")
    assert code == 0 and json.loads(out) == {"boards": []}
    store.save_magnetic("zeta", cal((1, 0, 0)))
    store.save_magnetic("alpha", cal((0, 0, 0)))
    store.save_magnetic("alpha", cal((0, 3, 4)))
    (tmp_path / "broken.json").write_text("{not json", encoding="utf-8")
    (tmp_path / "notes.json").write_text('{"hello": 1}', encoding="utf-8")  # not a calibration file
    code, out, err = _run(capsys, "calibrations", "--json")
    boards = json.loads(out)["boards"]
    assert code == 0 and [b["board"] for b in boards] == ["alpha", "zeta"]
    assert boards[0]["drift"]["max_step_ut"] == pytest.approx(5.0) and boards[1]["drift"]["max_step_ut"] is None
    assert "broken.json" in err and "unreadable" in err
    code, out, err = _run(capsys, "calibrations", "--board", "broken", "--json")
    assert code == 2 and out == "" and err.startswith("studio: error:") and err.count("\n") == 1
    code, out, _ = _run(capsys, "calibrations", "--board", "nobody", "--json")
    assert code == 0 and json.loads(out)["boards"][0]["calibrations"] == []
