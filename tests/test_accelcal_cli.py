"""`studio accelcal INPUT [--json]`: the DESIGN.md contract, exit codes, and the readable summary."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks.accelcal import simulate_robot
from studio.cli import main
from studio.samples import Sample
from studio.sources import write_csv_samples

KEYS = ["accepted", "model", "offset_g", "gain_inv", "flat_rotation", "positions_used", "residual_mg", "reasons"]


@pytest.fixture(scope="module")
def robot_csv(tmp_path_factory):
    t, accel, gyro, truth = simulate_robot(n_positions=24, seed=21)
    path = tmp_path_factory.mktemp("accelcal") / "robot.csv"
    with open(path, "w", newline="") as f:
        write_csv_samples([Sample(t_s=float(a), accel_g=tuple(b), gyro_dps=tuple(c)) for a, b, c in zip(t, accel, gyro)], f)
    return path, truth


def _run(capsys, *argv):
    code = main(["accelcal", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_json_contract_on_a_good_recording(robot_csv, capsys):
    path, truth = robot_csv
    code, out, err = _run(capsys, path, "--json")
    assert code == 0 and err == ""
    obj = json.loads(out)
    assert list(obj) == KEYS
    assert obj["accepted"] is True and obj["model"] == 10 and obj["positions_used"] == 24
    assert np.abs(np.array(obj["offset_g"]) - truth.offset_g).max() < 0.0002
    g = np.array(obj["gain_inv"])
    assert g.shape == (3, 3) and np.allclose(g, g.T)
    assert np.linalg.norm(g - truth.gain_inv_symmetric) < 5e-4
    r0 = np.array(obj["flat_rotation"])
    assert np.allclose(r0 @ r0.T, np.eye(3), atol=1e-9)
    assert 0 < obj["residual_mg"] < 0.3
    assert isinstance(obj["reasons"], list)


def test_options_model_and_flat_pose(robot_csv, capsys):
    path, _ = robot_csv
    obj = json.loads(_run(capsys, path, "--json", "--model", "7", "--flat-pose", "none")[1])
    assert obj["model"] == 7 and obj["flat_rotation"] is None
    g = np.array(obj["gain_inv"])
    assert np.allclose(g, np.diag(np.diag(g)))


def test_readable_summary(robot_csv, capsys):
    path, truth = robot_csv
    code, out, _ = _run(capsys, path)
    assert code == 0
    assert "ACCEPTED: 10-element, 24 poses used" in out
    assert "mg rms" in out and "R0^T * invW * (accel_raw - V)" in out
    assert "gyro offset at rest" in out


def test_rejected_fit_still_exits_zero_with_reasons(tmp_path, capsys):
    rng = np.random.default_rng(3)
    rows = []
    for k in range(3):  # three static poses only, with motion between
        up = np.eye(3)[k]
        rows += [tuple(up + rng.normal(0, 0.001, 3)) for _ in range(150)]
        rows += [tuple(rng.normal(0, 0.5, 3)) for _ in range(50)]
    path = tmp_path / "few.csv"
    with open(path, "w", newline="") as f:
        write_csv_samples([Sample(t_s=k / 100, accel_g=a) for k, a in enumerate(rows)], f)
    code, out, _ = _run(capsys, path, "--json")
    assert code == 0
    obj = json.loads(out)
    assert obj["accepted"] is False and obj["model"] is None and obj["positions_used"] == 3
    assert any("too few" in r for r in obj["reasons"])
    code, out, _ = _run(capsys, path)
    assert code == 0 and "REJECTED" in out and "too few" in out


def test_unusable_inputs_exit_two_with_one_line(tmp_path, capsys):
    code, out, err = _run(capsys, tmp_path / "missing.csv", "--json")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "no such file" in err
    mag_only = tmp_path / "mag.csv"
    mag_only.write_text("t_s,mag_x_ut,mag_y_ut,mag_z_ut\n0,1,2,3\n0.01,1,2,3\n")
    code, out, err = _run(capsys, mag_only, "--json")
    assert code == 2 and "no accelerometer" in err and len(err.strip().splitlines()) == 1
    garbage = tmp_path / "garbage.bin"
    garbage.write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 4000, dtype=np.uint8)))
    code, out, err = _run(capsys, garbage, "--json")
    # Random bytes are either unreadable (2) or readable with nothing to fit in them.
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_csv_with_bad_cells_does_not_crash(tmp_path, capsys):
    path = tmp_path / "bad.csv"
    path.write_text("t_s,accel_x_g,accel_y_g,accel_z_g\n0,0,0,1\n0.01,abc,0,1\n0.02,nan,,1\n0.03,0,0,1\n")
    code, out, _ = _run(capsys, path, "--json")
    assert code == 0
    obj = json.loads(out)
    assert obj["accepted"] is False and obj["reasons"]
