"""Exports true to the library versions they name (issue 27 item 6): x-io Fusion before and after 1.2,
imufusion's own model, Adafruit's EEPROM backend, ArduPilot's COMPASS_SCALE and COMPASS_OFFS_MAX.

Oracles: imufusion (x-io's Python package, the library itself) for Fusion 1.2+; for Fusion ≤ 1.1.2 its
FusionCalibrationMagnetic formula written out from that source (softIronMatrix · uncalibrated −
hardIronOffset); Adafruit_Sensor_Calibration_EEPROM's save order ([0], [4], [8], [1], [2], [5]) and its
mirrored load, written out here.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from studio.calibration import formats
from studio.calibration.magnetic import MagCalibration
from studio.cli import main
from tests.magdata import write_sim_csv

C_FLOAT = r"[-+]?(?:\d+\.\d*(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)f"
W = ((1.03, 0.02, -0.01), (0.02, 0.97, 0.015), (-0.01, 0.015, 1.0))
PHONE = MagCalibration(10, (60.0, -70.0, 410.0), W, 45.0, 2.0)  # a Nexus 5's hard iron, 3 % soft iron


def _fusion_numbers(text):
    soft = re.search(r"const FusionMatrix softIronMatrix = \{([^}]*)\};", text).group(1)
    hard = re.search(r"const FusionVector hardIronOffset = \{([^}]*)\};", text).group(1)
    as_floats = [float(x[:-1]) for x in re.findall(C_FLOAT, soft)], [float(x[:-1]) for x in re.findall(C_FLOAT, hard)]
    return np.array(as_floats[0]).reshape(3, 3), np.array(as_floats[1])


def _raw(n=200, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    return 45.0 * d / np.linalg.norm(d, axis=1, keepdims=True) @ np.linalg.inv(np.array(W)).T + PHONE.hard_iron_ut


def test_fusion_export_applied_by_imufusion_gives_the_studio_field():
    imufusion = pytest.importorskip("imufusion")
    soft, hard = _fusion_numbers(formats.fusion_c(PHONE))
    raw = _raw()
    got = np.array([imufusion.model_magnetic(m, soft, hard) for m in raw])
    assert np.max(np.abs(got - PHONE.apply_array(raw))) < 1e-3
    text = formats.fusion_c(PHONE)
    assert "FusionModelMagnetic" in text and "FusionCalibrationMagnetic" in text and "v1.3" in text


def test_fusion_up_to_1_1_2_subtracts_the_hard_iron_after_the_soft_iron():
    raw = _raw()
    new_soft, new_hard = _fusion_numbers(formats.fusion_c(PHONE))
    old_soft, old_hard = _fusion_numbers(formats.export_text(PHONE, "fusion-1.1"))
    old_model = raw @ old_soft.T - old_hard  # Fusion <= 1.1.2: softIronMatrix * uncalibrated - hardIronOffset
    assert np.max(np.abs(old_model - PHONE.apply_array(raw))) < 1e-3
    # the 1.2 file read by Fusion <= 1.1.2 is off by (invW - I)·V, the 12 µT for this phone
    wrong = raw @ new_soft.T - new_hard
    off = np.linalg.norm(wrong - PHONE.apply_array(raw), axis=1)
    expect = np.linalg.norm((np.array(W) - np.eye(3)) @ np.array(PHONE.hard_iron_ut))
    assert off == pytest.approx(np.full(len(raw), expect), rel=1e-4) and expect > 10.0
    assert "v1.1.2" in formats.export_text(PHONE, "fusion-1.1")


def test_adafruit_note_names_what_the_eeprom_backend_keeps():
    w = ((1.0, 0.25, 0.0), (0.05, 1.0, 0.1), (0.0, -0.2, 1.0))
    cal = MagCalibration(10, (1.0, 2.0, 3.0), w, 50.0, 1.0)
    text = formats.adafruit_c(cal)
    soft = {int(i): float(v[:-1]) for i, v in re.findall(r"cal\.mag_softiron\[(\d)\] = (" + C_FLOAT + ");", text)}
    saved = [soft[0], soft[4], soft[8], soft[1], soft[2], soft[5]]  # the EEPROM backend's offsets[10..15]
    loaded = np.array([[saved[0], saved[3], saved[4]], [saved[3], saved[1], saved[5]], [saved[4], saved[5], saved[2]]])
    assert np.allclose(loaded[np.triu_indices(3)], np.array(w)[np.triu_indices(3)])  # the upper triangle survives
    assert not np.allclose(loaded, np.array(w))  # the lower one does not
    assert "upper" in text and "EEPROM" in text and "SDFat" in text and "all 9" in text
    (note,) = formats.export_notes(cal, "adafruit")
    assert "EEPROM" in note and "upper triangle" in note and "SDFat" in note
    assert "symmetric part" not in note  # what the old note wrongly said


@pytest.mark.parametrize("v_ut, expect", [((100.0, 0.0, 0.0), None), ((230.0, 0.0, 0.0), "2300"),
                                          ((0.0, 410.0, 0.0), "beyond")])
def test_ardupilot_offsets_max_advice_stays_inside_its_documented_range(v_ut, expect):
    cal = MagCalibration(10, v_ut, ((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)), 48.0, 1.0)
    text = formats.ardupilot_params(cal)
    assert "COMPASS_SCALE,1\n" in text
    notes = formats.export_notes(cal, "ardupilot")
    if expect is None:
        assert "COMPASS_OFFS_MAX" not in text and notes == ()
        return
    (note,) = notes
    advised = [float(x) for x in re.findall(r"set COMPASS_OFFS_MAX to (\d+)", text)]
    assert all(500.0 <= x <= 3000.0 for x in advised)  # @Range: 500 3000
    assert expect in text and expect in note and "500-3000" in text


def test_the_cli_writes_fusion_1_1(tmp_path, capsys):
    csv = write_sim_csv(tmp_path / "board.csv", "tumble", 60.0, seed=1)
    out = tmp_path / "cal.h"
    assert main(["magcal", str(csv), "--export", "fusion-1.1", "-o", str(out)]) == 0
    capsys.readouterr()
    assert "v1.1.2" in out.read_text(encoding="utf-8")
