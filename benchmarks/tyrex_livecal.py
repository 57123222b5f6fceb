"""kalman9 from the raw phone magnetometer with the studio's live magnetic calibration, beside VQF on Android's calibration (tyrex data).

Usage: python benchmarks/tyrex_livecal.py [--data ../shared/data/tyrex] [--only NAME_PART]

For each of the shared Nexus 5 sequences (../shared/data/tyrex/README.md): `studio fuse`'s own path
(`studio.fusion.offline.fuse_input`) runs kalman9 with `--mag-calibration live` on imu.csv's raw
magnetometer (hard iron ≈ 420 µT), and VQF 9D and kalman9 on the magnetometer minus Android's held
hard-iron estimate (`android_mag_bias.csv`, the input VQF gets in the issue's table). Each output is
turned from magnetic to true north (the site's declination, +1.475°, as the README says) and compared
with the motion-capture reference at its valid frames: the error is the angle of q_ref* ⊗ q_est (°),
averaged over the sequence (the estimate at or just before each frame; frames before the estimator's
first output are left out). The last two columns count only the frames from the first live calibration in
use on (what the filter does once calibrated, without the warm-up on the raw field). Prints each
sequence, then the means per area (clean, disturbed).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from studio.fusion.offline import FuseOptions, fuse_input  # noqa: E402
from studio.rotations import quat_mul_np  # noqa: E402

DECLINATION_DEG = 1.475
"""WMM2015 at the site (the data's README): Android's and the studio's north is magnetic."""


def _csv(path: Path) -> np.ndarray:
    return np.genfromtxt(path, delimiter=",", skip_header=1)


def attitude_error_deg(t_est: np.ndarray, q_est: np.ndarray, ref: np.ndarray, from_s: float = -math.inf) -> float:
    """Mean angle (°) between the estimate (body → ENU, magnetic north) and the reference at its valid
    frames (from `from_s` on)."""
    h = math.radians(-DECLINATION_DEG) / 2.0
    q_true = quat_mul_np(np.tile([math.cos(h), 0.0, 0.0, math.sin(h)], (len(q_est), 1)), q_est)
    t_ref, valid, q_ref = ref[:, 0], ref[:, 1] == 1, ref[:, 2:6]
    i = np.searchsorted(t_est, t_ref, side="right") - 1
    use = valid & (i >= 0) & (t_ref >= from_s)
    use[use] &= ~np.isnan(q_true[i[use], 0])
    d = np.abs(np.sum(q_true[i[use]] * q_ref[use], axis=1))
    return float(np.degrees(2.0 * np.arccos(np.clip(d, 0.0, 1.0))).mean())


def android_calibrated_csv(seq: Path, out: Path) -> Path:
    """imu.csv with the magnetometer minus Android's held hard-iron estimate (sample and hold)."""
    imu = _csv(seq / "imu.csv")
    bias = np.atleast_2d(_csv(seq / "android_mag_bias.csv"))
    k = np.clip(np.searchsorted(bias[:, 0], imu[:, 0], side="right") - 1, 0, None)
    imu[:, 7:10] -= bias[k, 1:4]
    header = (seq / "imu.csv").read_text().splitlines()[0]
    np.savetxt(out, imu, delimiter=",", header=header, comments="", fmt="%.9g")
    return out


def run(seq: Path, tmp: Path) -> dict[str, float | str]:
    ref = _csv(seq / "reference.csv")
    cal_csv = android_calibrated_csv(seq, tmp / f"{seq.name}_android.csv")

    def fused(path, algorithm, live=False):
        out = fuse_input(FuseOptions(str(path), algorithm, "Android", mag_calibration="live" if live else None))
        h = out.header
        return out, out.table[:, h.index("t_s")], out.table[:, [h.index(c) for c in ("qw", "qx", "qy", "qz")]]

    live, t_l, q_l = fused(seq / "imu.csv", "kalman9", live=True)
    start = live.live_calibration.first_in_use_s
    start = math.inf if start is None else start
    _, t_v, q_v = fused(cal_csv, "vqf")
    _, t_k, q_k = fused(cal_csv, "kalman9")
    return {"kalman9 live": attitude_error_deg(t_l, q_l, ref), "kalman9 Android": attitude_error_deg(t_k, q_k, ref),
            "vqf Android": attitude_error_deg(t_v, q_v, ref),
            "live, calibrated": attitude_error_deg(t_l, q_l, ref, start),
            "VQF, same frames": attitude_error_deg(t_v, q_v, ref, start), "note": " ".join(live.notes)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "tyrex"))
    ap.add_argument("--only", default="", help="run only the sequences whose name contains this")
    args = ap.parse_args(argv)
    cols = ("kalman9 live", "kalman9 Android", "vqf Android", "live, calibrated", "VQF, same frames")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        with tarfile.open(Path(args.data) / "tyrex_nexus5.tar.xz", "r:xz") as tar:
            tar.extractall(tmp, filter="data")
        seqs = sorted(p for p in (tmp / "tyrex").iterdir() if p.is_dir() and args.only in p.name)
        print(f"{'sequence':<36}" + "".join(f"{c:>17}" for c in cols) + "   (mean attitude error, °)")
        by_area: dict[str, list[dict]] = {"NoDist": [], "Dist": []}
        for seq in seqs:
            r = run(seq, tmp)
            by_area[seq.name.split("_")[2]].append(r)
            print(f"{seq.name:<36}" + "".join(f"{r[c]:17.2f}" for c in cols) + f"\n    {r['note']}", flush=True)
        for area, rows in by_area.items():
            if rows:
                means = {c: statistics.mean(r[c] for r in rows) for c in cols}
                print(f"{'mean ' + area + f' ({len(rows)})':<36}" + "".join(f"{means[c]:17.2f}" for c in cols)
                      + f"   live / VQF: {means['kalman9 live'] / means['vqf Android']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
