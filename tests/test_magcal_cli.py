"""`studio magcal`: the JSON contract, the packet output, exit codes and the readable summary."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from firmware_protocol.motioncal import crc16_a001
from studio.cli import main

KEYS = {"accepted", "model", "hard_iron_ut", "soft_iron_inv", "field_ut", "fit_error_pct", "gaps_pct",
        "variance_pct", "wobble_pct", "points_used", "reasons",
        "ready", "ready_reasons"}  # the page's ready rule, issue 27 (no accelerometer here: no inclination_deg)
V_TRUE = np.array([310.0, -120.0, 640.0])


def write_csv(path, mag, t=None):
    with open(path, "w", encoding="utf-8") as f:
        f.write("t_s,mag_x_ut,mag_y_ut,mag_z_ut\n")
        for i, m in enumerate(mag):
            cells = ["" if not math.isfinite(c) else repr(float(c)) for c in m]
            f.write(f"{i / 100.0 if t is None else t[i]!r},{','.join(cells)}\n")
    return path


def tumble_mag(n=3000, seed=0):
    """A 30 s random walk of directions over the sphere: B = 48 µT, V_TRUE, mild soft iron, 1 µT noise."""
    rng = np.random.default_rng(seed)
    d = np.cumsum(rng.normal(size=(n, 3)) * 0.08, axis=0) + rng.normal(size=3)
    d = np.sin(d)  # bounded, wandering over every octant
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    w = np.array([[1.1, 0.05, 0.0], [0.05, 0.92, -0.03], [0.0, -0.03, 1.0]])
    return d * 48.0 @ w.T + V_TRUE + rng.normal(0, 1.0, (n, 3))


@pytest.fixture(scope="module")
def good_csv(tmp_path_factory):
    return write_csv(tmp_path_factory.mktemp("magcal") / "tumble.csv", tumble_mag())


def run_json(capsys, *argv):
    code = main(["magcal", *map(str, argv), "--json"])
    out = capsys.readouterr().out.splitlines()
    return code, json.loads(out[0]), out[1:]


def test_json_contract_on_a_good_tumble(good_csv, capsys):
    code, obj, rest = run_json(capsys, good_csv)
    assert code == 0 and set(obj) == KEYS and rest == []
    assert obj["accepted"] is True and obj["model"] in (7, 10)
    assert np.linalg.norm(np.array(obj["hard_iron_ut"]) - V_TRUE) < 1.0
    w = np.array(obj["soft_iron_inv"])
    assert w.shape == (3, 3) and np.allclose(w, w.T) and np.linalg.det(w) == pytest.approx(1.0, abs=1e-9)
    assert 40 < obj["field_ut"] < 55 and obj["fit_error_pct"] < 5 and 0 <= obj["gaps_pct"] <= 100
    assert isinstance(obj["points_used"], int) and obj["points_used"] > 300
    assert all(isinstance(r, str) for r in obj["reasons"])


def test_forced_model(good_csv, capsys):
    code, obj, _ = run_json(capsys, good_csv, "--model", "4")
    assert code == 0 and obj["model"] == 4 and obj["soft_iron_inv"] == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]


def test_motioncal_packet_to_file_and_stdout(good_csv, tmp_path, capsys):
    out = tmp_path / "cal.bin"
    assert main(["magcal", str(good_csv), "--json", "--motioncal-packet", str(out)]) == 0
    obj = json.loads(capsys.readouterr().out.splitlines()[0])
    pkt = out.read_bytes()
    assert len(pkt) == 68 and pkt[:2] == b"\x75\x54" and crc16_a001(pkt) == 0
    assert np.allclose(np.frombuffer(pkt[26:38], "<f4"), obj["hard_iron_ut"], atol=1e-3)
    code, obj2, rest = run_json(capsys, good_csv, "--motioncal-packet", "-")
    assert code == 0 and rest and bytes.fromhex(rest[0]) == pkt


def test_rejected_input_still_exits_zero_with_reasons(tmp_path, capsys):
    path = write_csv(tmp_path / "still.csv", np.tile([20.0, 5.0, -30.0], (500, 1)))
    code, obj, _ = run_json(capsys, path)
    assert code == 0 and set(obj) == KEYS and obj["accepted"] is False and obj["reasons"]
    assert all(math.isfinite(v) for v in obj["hard_iron_ut"] + [obj["field_ut"], obj["fit_error_pct"]])
    assert obj["model"] in (4, 7, 10)


def test_bad_rows_are_survived(tmp_path, capsys):
    mag = tumble_mag(seed=1)
    mag[::50] = np.nan
    mag[7::97] = 1e9
    code, obj, _ = run_json(capsys, write_csv(tmp_path / "bad.csv", mag))
    assert code == 0 and obj["accepted"] is True
    assert np.linalg.norm(np.array(obj["hard_iron_ut"]) - V_TRUE) < 1.0


@pytest.mark.parametrize("content", [None, "t_s,accel_x_g,accel_y_g,accel_z_g\n0,0,0,1\n", "hello\x00\xff garbage"])
def test_unusable_input_exits_two_with_one_line(tmp_path, capsys, content):
    path = tmp_path / "in.csv"
    if content is not None:
        path.write_bytes(content.encode("latin-1"))
    code = main(["magcal", str(path if content is not None else tmp_path / "missing.csv"), "--json"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("studio: error:") and "\n" not in err


def test_readable_summary(good_csv, capsys):
    assert main(["magcal", str(good_csv)]) == 0
    out = capsys.readouterr().out
    assert "ACCEPTED" in out and "hard iron V" in out and "invW · (mag_raw − V)" in out


@pytest.mark.parametrize("live, offline", [
    ("A new fit (fit error 2.12 %) is not better than the calibration in use (2.11 %).",
     "A later refit (fit error 2.12 %) was not better than the fit accepted earlier in this file (2.11 %), so that "
     "fit is the result."),
    ("the new 10-element fit (2.12 %) is not better than the 7-element calibration in use (2.11 % aged): keeping it",
     "A later 10-element refit (2.12 %) was not better than the 7-element fit accepted earlier in this file "
     "(2.11 % aged), so that fit is the result."),
    ("The board was turned about one axis only.", "The board was turned about one axis only."),
])
def test_offline_wording_of_live_reasons(live, offline):
    from studio.calibration.offline import offline_reason

    assert offline_reason(live) == offline


def test_the_offline_summary_never_speaks_of_a_calibration_in_use(tmp_path, capsys):
    """Seed 1's last refit is not better than the accepted fit: live that reads "keeping the one in use"."""
    path = write_csv(tmp_path / "t1.csv", tumble_mag(seed=1))
    assert main(["magcal", str(path)]) == 0
    text = capsys.readouterr().out
    code, obj, _ = run_json(capsys, path)
    for words in [text] + obj["reasons"]:
        assert "in use" not in words and "keeping" not in words
    assert any("accepted earlier in this file" in r for r in obj["reasons"])
