"""Issue 27 item 7: the same calibration saved twice is recorded once; a drift per day needs a day of history."""

from __future__ import annotations

import pytest

from studio.calibration import history, store
from studio.calibration.history import SavedCalibration, drift, drift_text
from studio.calibration.magnetic import MagCalibration
from studio.cli import main
from tests.magdata import write_sim_csv

EYE = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _cal(v, created):
    return MagCalibration(10, v, EYE, 48.0, 2.0, 10.0, 2.0, 1.5, 64.0, 400, created)


def test_the_same_numbers_fitted_again_later_are_one_calibration(tmp_path):
    store.save_magnetic("b", _cal((1.0, 2.0, 3.0), "2026-01-01T10:00:00Z"), tmp_path)
    store.save_magnetic("b", _cal((1.0, 2.0, 3.0), "2026-01-01T10:05:00Z"), tmp_path)  # refit of the same file
    store.save_magnetic("b", _cal((1.0, 2.0, 3.5), "2026-01-01T10:06:00Z"), tmp_path)
    cals, _ = history.board_calibrations("b", tmp_path)
    assert [c.calibration.hard_iron_ut for c in cals] == [(1.0, 2.0, 3.0), (1.0, 2.0, 3.5)]
    assert store.same_magnetic(_cal((1.0, 2.0, 3.0), "x"), _cal((1.0, 2.0, 3.0), "y"))
    assert not store.same_magnetic(_cal((1.0, 2.0, 3.0), "x"), _cal((1.0, 2.0, 3.0 + 1e-6), "x"))


def test_magcal_save_twice_records_once_and_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("STUDIO_CAL_DIR", str(tmp_path / "cals"))
    csv = write_sim_csv(tmp_path / "board.csv", "tumble", 60.0, seed=1)
    assert main(["magcal", str(csv), "--save", "k1"]) == 0
    first = capsys.readouterr().out
    assert main(["magcal", str(csv), "--save", "k1"]) == 0
    second = capsys.readouterr().out
    assert "(1 calibration in its history)" in first
    assert "nothing new recorded" in second and "(1 calibration in its history)" in second
    cals, _ = history.board_calibrations("k1")
    assert len(cals) == 1
    assert main(["calibrations", "--board", "k1"]) == 0
    assert "no rate (fewer than two calibrations)" in capsys.readouterr().out


def _saved(when, v):
    return SavedCalibration(when, _cal(v, when))


def test_a_drift_per_day_needs_a_day():
    minutes = [_saved("2026-01-01T10:00:00Z", (0.0, 0.0, 0.0)), _saved("2026-01-01T10:10:00Z", (0.5, 0.0, 0.0))]
    d = drift(minutes)
    assert d.hard_iron_ut_per_day is None and d.max_step_ut == pytest.approx(0.5)  # not 72 µT/day
    assert drift_text(d, 2).startswith("too recent to say")
    almost = [minutes[0], _saved("2026-01-02T09:59:59Z", (0.5, 0.0, 0.0))]
    assert drift(almost).hard_iron_ut_per_day is None
    day = [minutes[0], _saved("2026-01-02T10:00:00Z", (0.5, 0.0, 0.0))]
    assert drift(day).hard_iron_ut_per_day == pytest.approx(0.5)
    assert "+0.500 µT/day" in drift_text(drift(day), 2)


def test_the_page_says_too_recent_to_say():
    from web.magcal_view import history_html

    entries = [_saved("2026-01-01T10:00:00Z", (0.0, 0.0, 0.0)), _saved("2026-01-01T10:10:00Z", (0.5, 0.0, 0.0))]
    page = history_html([e.to_json() for e in entries], drift(entries).to_json(), None)
    assert "too recent to say" in page and "µT/day" not in page
