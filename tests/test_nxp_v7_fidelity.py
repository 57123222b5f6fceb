"""NXP V7 fidelity: `studio fuse` with NXP's algorithms reproduces NXP V7.20's own outputs (../shared/data/nxp_v7) step by step.

The golden vectors are NXP's unmodified C code run on fixed inputs; the metric is the README's: per case
and algorithm, the angle between NXP's and our quaternion at NXP's step times (step 0 and the first 2 s
left out), median ≤ 0.05° and 99th percentile ≤ 0.5°.
"""

from __future__ import annotations

import csv
import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from studio.cli import main
from tests.rotation_oracle import angle_deg

def _data_dir() -> Path:
    """../shared/data/nxp_v7 beside the repo root (a worktree sits one level deeper, so the nearest ancestor)."""
    for parent in Path(__file__).resolve().parents[1:]:
        if (parent / "shared" / "data" / "nxp_v7" / "cases.json").exists():
            return parent / "shared" / "data" / "nxp_v7"
    return Path(__file__).resolve().parents[2] / "shared" / "data" / "nxp_v7"


DATA = _data_dir()
FRAMES = {"ned": "NED", "android": "Android", "win8": "Win8"}
CODES = {"3DOF_G_BASIC": "Q3", "3DOF_B_BASIC": "Q3M", "3DOF_Y_BASIC": "Q3G", "6DOF_GB_BASIC": "Q6MA",
         "6DOF_GY_KALMAN": "Q6AG", "9DOF_GBY_KALMAN": "Q9"}
MAG_CODES = {"Q3M", "Q6MA", "Q9"}



def _cases():
    return json.loads((DATA / "cases.json").read_text())["cases"]


def _read_gz_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with gzip.open(path, "rt", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


@pytest.fixture(scope="module")
def inputs_dir(tmp_path_factory):
    """The inputs uncompressed (studio fuse reads CSV files)."""
    out = tmp_path_factory.mktemp("nxp_inputs")
    for gz in (DATA / "inputs").glob("*.csv.gz"):
        (out / gz.name[:-3]).write_bytes(gzip.decompress(gz.read_bytes()))
    return out


def _angles_deg(q_ref: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The angle between the rotations in degrees (scipy, on the normalised quaternions), 180 where ours is
    missing. 2·acos|⟨q_ref, q⟩| on float32-printed quaternions would read about 0.05° for equal ones."""
    return np.nan_to_num(angle_deg(q_ref, q), nan=180.0)


def _fuse(tmp_path, inputs_dir, case, code, *extra):
    out = tmp_path / f"{case['case']}.{code}.csv"
    args = ["fuse", str(inputs_dir / f"{case['input']}.csv"),
            "--algorithm", code, "--frame", case["frame"], "-o", str(out), "--force", *extra]  # a case runs twice
    if case["mode"] == "fixed":
        args += ["--calibration", str(DATA / case["calibration"])]
    assert main(args) == 0
    with open(out, newline="") as f:
        table = list(csv.reader(f))
    return table[0], table[1:]


def _columns_at(header, rows, times: np.ndarray, names) -> np.ndarray:
    """Our rows' `names` columns at the given times (NaN where no row has that time or the cell is empty)."""
    t = np.array([float(r[0]) for r in rows])
    qi = [header.index(c) for c in names]
    q = np.array([[float(r[i]) if r[i] else np.nan for i in qi] for r in rows])
    idx = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    got = q[idx]
    got[np.abs(t[idx] - times) > 1e-9] = np.nan
    return got


def _ours_at(header, rows, times: np.ndarray) -> np.ndarray:
    return _columns_at(header, rows, times, ("qw", "qx", "qy", "qz"))


@pytest.mark.parametrize("case", _cases(), ids=lambda c: c["case"])
def test_every_algorithm_matches_nxp(case, tmp_path, inputs_dir):
    _, rows = _read_gz_csv(DATA / case["output"])
    by_alg: dict[str, list[list[str]]] = {}
    for r in rows:
        by_alg.setdefault(r[1], []).append(r)
    failures = []
    for v7, code in CODES.items():
        ref = by_alg[v7]
        t = np.array([float(r[0]) for r in ref])
        q_ref = np.array([[float(x) for x in r[2:6]] for r in ref])
        header, ours = _fuse(tmp_path, inputs_dir, case, v7 if code == "Q9" else code)
        d = _angles_deg(q_ref, _ours_at(header, ours, t))
        keep = (np.arange(len(t)) > 0) & (t >= 2.0)
        med, p99 = float(np.median(d[keep])), float(np.percentile(d[keep], 99))
        if not (med <= 0.05 and p99 <= 0.5):
            failures.append(f"{code}: median {med:.4f}°, p99 {p99:.4f}°")
        # the angles follow NXP's per-frame definitions (roll, pitch, yaw, compass; 0 at the reset step)
        ang_ref = np.array([[float(x) for x in r[6:10]] for r in ref])
        ang = _columns_at(header, ours, t, ("roll_deg", "pitch_deg", "yaw_deg", "compass_deg"))
        diff = np.abs((ang - ang_ref + 180.0) % 360.0 - 180.0)
        assert np.all(diff[0] == 0.0), (code, ang[0], ang_ref[0])
        worst = np.nanpercentile(diff[keep], 99, axis=0)
        if not np.all(worst <= 0.5):
            failures.append(f"{code} angles: p99 {np.round(worst, 3)}°")
    assert not failures, f"{case['case']}: " + "; ".join(failures)


@pytest.mark.parametrize("code", ["Q9", "Q3"])
@pytest.mark.parametrize("case", [c for c in _cases() if c["mode"] == "live"], ids=lambda c: c["case"])
def test_live_magcal_events_match_nxp(case, code, tmp_path, inputs_dir):
    """NXP's live calibration runs whatever the algorithm; its solver completions match NXP's."""
    ev_path = tmp_path / "events.csv"
    _fuse(tmp_path, inputs_dir, case, code, "--magcal-out", str(ev_path))
    with open(ev_path, newline="") as f:
        ours = list(csv.DictReader(f))
    head, ref = _read_gz_csv(DATA / f"nxp/{case['case']}.magcal.csv.gz")
    ref = [dict(zip(head, r)) for r in ref]
    assert len(ours) == len(ref)
    for a, b in zip(ours, ref):
        assert abs(float(a["t_s"]) - float(b["t_s"])) < 1e-9 and int(float(a["model"])) == int(b["model"])
        assert int(float(a["accepted"])) == int(b["accepted"])
        for k in ("V_x", "V_y", "V_z", "B_ut"):
            assert abs(float(a[k]) - float(b[k])) <= 0.05, (k, a[k], b[k])
        for i in range(3):
            for j in range(3):
                k = f"invW_{i}{j}"
                assert abs(float(a[k]) - float(b[k])) <= 1e-3, (k, a[k], b[k])


def test_oversample_sets_the_fusion_step(tmp_path, inputs_dir):
    """--oversample N: one step per N rows, each holding from its closing row until the next one closes."""
    case = {"case": "os", "input": "static_poses", "frame": "android", "mode": "fixed",
            "calibration": "cal/static_poses.cal.json"}
    for n in (5, 8):
        header, rows = _fuse(tmp_path, inputs_dir, case, "Q3G", "--oversample", str(n))
        qw = [r[header.index("qw")] for r in rows]
        assert all(v == "" for v in qw[: n - 1]) and qw[n - 1] != ""
        q = np.array([[float(r[header.index(c)]) for c in ("qw", "qx", "qy", "qz")] for r in rows[n - 1:]])
        changes = np.flatnonzero(np.any(np.diff(q, axis=0) != 0, axis=1)) + n  # rows where a new step shows
        assert len(changes) == 0 or np.all((changes + 1) % n == 0)


def test_frames_give_their_own_quaternions(tmp_path, inputs_dir):
    """The same input in NED and Android: different global frames, so different quaternions (NXP's too)."""
    base = {"case": "fr", "input": "static_poses", "mode": "fixed", "calibration": "cal/static_poses.cal.json"}
    h1, r1 = _fuse(tmp_path, inputs_dir, {**base, "frame": "ned"}, "Q6MA")
    h2, r2 = _fuse(tmp_path, inputs_dir, {**base, "frame": "android"}, "Q6MA")
    q1 = np.array([float(x) for x in r1[1000][1:5]])
    q2 = np.array([float(x) for x in r2[1000][1:5]])
    assert abs(abs(q1 @ q2) - 1) > 1e-3


def test_calibration_changes_the_nxp_compass(tmp_path, inputs_dir):
    """--calibration is NXP's stored calibration: a different hard iron turns the 2-D compass."""
    cal = json.loads((DATA / "cal/static_poses.cal.json").read_text())
    cal["hard_iron_ut"] = [10.0, -5.0, 0.0]
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(cal))
    base = {"case": "cal", "input": "static_poses", "frame": "android", "mode": "fixed",
            "calibration": "cal/static_poses.cal.json"}
    h1, r1 = _fuse(tmp_path, inputs_dir, base, "Q3M")
    out = tmp_path / "shifted.csv"
    assert main(["fuse", str(inputs_dir / "static_poses.csv"), "--algorithm", "Q3M", "--frame", "android",
                 "--calibration", str(path), "-o", str(out)]) == 0
    with open(out, newline="") as f:
        r2 = list(csv.reader(f))[1:]
    q1 = np.array([float(x) for x in r1[500][1:5]])
    q2 = np.array([float(x) for x in r2[500][1:5]])
    assert angle_deg(q1, q2) > 1.0


def test_studio_filter_takes_calibration_first(tmp_path, inputs_dir):
    """kalman9 with --calibration equals kalman9 on the calibrated magnetometer (the studio's filter, own name)."""
    from studio.calibration.formats import load_calibration_file
    from studio.sources import load_sample_arrays

    cal_path = DATA / "cal/tumble_1.cal.json"
    src = inputs_dir / "tumble_1.csv"
    out1 = tmp_path / "k9.csv"
    assert main(["fuse", str(src), "--algorithm", "kalman9", "--calibration", str(cal_path), "-o", str(out1)]) == 0
    arrays = load_sample_arrays(str(src))
    cal = load_calibration_file(cal_path).calibration
    raw = np.loadtxt(src, delimiter=",", skiprows=1)
    raw[:, 7:10] = cal.apply_array(raw[:, 7:10])
    pre = tmp_path / "pre.csv"
    with open(src) as f:
        head = f.readline().strip()
    np.savetxt(pre, raw, delimiter=",", header=head, comments="", fmt="%.10g")
    out2 = tmp_path / "k9pre.csv"
    assert main(["fuse", str(pre), "--algorithm", "kalman9", "-o", str(out2)]) == 0
    a = np.genfromtxt(out1, delimiter=",", skip_header=1)[:, 1:5]
    b = np.genfromtxt(out2, delimiter=",", skip_header=1)[:, 1:5]
    assert len(arrays) == len(a)
    ok = np.isfinite(a[:, 0]) & np.isfinite(b[:, 0])
    assert ok.sum() > len(a) // 2
    assert np.allclose(np.abs(np.sum(a[ok] * b[ok], axis=1)), 1.0, atol=1e-6)


def test_nxp_name_is_not_a_studio_filter():
    """No NXP name aliases the studio's filters any more: each names NXP's own algorithm (live: its stream estimator)."""
    from studio.fusion import canonical_algorithm, make_estimator
    from studio.fusion.kalman import KalmanEstimator

    for name, code in (("Q9", "Q9"), ("9DOF_GBY_KALMAN", "Q9"), ("Q6AG", "Q6AG"), ("Q3", "Q3")):
        assert canonical_algorithm(name) == code
        assert not isinstance(make_estimator(name), KalmanEstimator)
    assert canonical_algorithm("kalman9") == "kalman9"


def test_magcal_out_needs_live_calibration(tmp_path, inputs_dir):
    args = ["fuse", str(inputs_dir / "static_poses.csv"), "--algorithm", "Q9", "-o", str(tmp_path / "o.csv"),
            "--calibration", str(DATA / "cal/static_poses.cal.json"), "--magcal-out", str(tmp_path / "e.csv")]
    assert main(args) != 0
    assert main(["fuse", str(inputs_dir / "static_poses.csv"), "--algorithm", "kalman9", "--oversample", "5",
                 "-o", str(tmp_path / "o.csv")]) != 0


def test_fuse_help_names_the_three_kinds(capsys):
    """`studio fuse --help` says which algorithms are NXP's, which the studio's, which references."""
    with pytest.raises(SystemExit):
        main(["fuse", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "NXP's algorithms as NXP V7.20's code computes them" in text
    assert "Q3, Q3M, Q3G, Q6MA, Q6AG, Q9" in text and "9DOF_GBY_KALMAN" in text
    assert "The studio's own filters: altitude, tilt, compass2d, gyro, ecompass, kalman6, kalman9" in text
    assert "vqf, vqf6d, fusion, fusion6d are reference algorithms" in text
