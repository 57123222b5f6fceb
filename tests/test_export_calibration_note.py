"""`studio export` says which magnetic calibration it applied, when it was made, and whether it fits."""

from __future__ import annotations

from studio.calibration.magnetic import MagCalibration
from studio.cli import main
from studio.calibration.offline import calibrate_samples
from studio.sources import load_samples
from tests.test_export_csv import make_recording

PHONE = MagCalibration(model=10, hard_iron_ut=(410.0, -220.0, 130.0), field_ut=48.0, fit_error_pct=1.5,
                       gaps_pct=2.0, variance_pct=1.0, wobble_pct=1.0, inclination_deg=65.0, points_used=600,
                       created_utc="2026-12-01T10:00:00Z")


def _export_note(tmp_path, capsys, cal: MagCalibration, reads: int = 300) -> str:
    rec = make_recording(tmp_path / "with-cal.sfr", reads=reads, header={"calibration": {"magnetic": cal.to_json()}})
    assert main(["export", str(rec), "--to", "csv", "-o", str(tmp_path / "out.csv"), "--no-progress"]) == 0
    return next(line for line in capsys.readouterr().err.splitlines() if "magnetic calibration" in line)


def test_a_foreign_calibration_is_named_dated_and_said_not_to_fit(tmp_path, capsys):
    note = _export_note(tmp_path, capsys, PHONE)
    assert "applied the 10-element magnetic calibration from the recording header, made 2026-12-01T10:00:00Z" in note
    assert "does NOT fit these readings" in note and "48.0 µT" in note


def test_the_recordings_own_calibration_is_said_to_fit(tmp_path, capsys):
    rec = make_recording(tmp_path / "own.sfr", reads=3000)  # 30 s of tumbling: enough for a fit
    own = calibrate_samples(load_samples(str(rec))).calibration
    assert own is not None
    note = _export_note(tmp_path, capsys, own, reads=3000)
    assert "it fits these readings" in note, note
