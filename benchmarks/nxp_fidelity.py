"""NXP V7 fidelity: the angle between NXP V7.20's own quaternions and `studio fuse`'s, per case and algorithm.

Usage: python benchmarks/nxp_fidelity.py [--data ../shared/data/nxp_v7]
Runs every case of the golden vectors (cases.json) through `studio fuse`'s library path with the case's
frame and calibration mode, and prints the median and 99th percentile of the angle at NXP's step times,
step 0 and the first `skip_s` seconds left out: the metric of the data set's README. The angle comes from
scipy's Rotation (tests/rotation_oracle.py), not from the studio's own quaternion code.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from studio.fusion.offline import FuseOptions, fuse_input  # noqa: E402
from tests.rotation_oracle import angle_deg  # noqa: E402


def _rows(path: Path) -> list[list[str]]:
    with gzip.open(path, "rt", newline="") as f:
        return list(csv.reader(f))


def case_figures(data: Path, case: dict, skip_s: float, codes: dict[str, str], work: Path) -> dict[str, tuple]:
    """(median, p99) in degrees per studio code for one case."""
    src = work / f"{case['input']}.csv"
    if not src.exists():
        src.write_bytes(gzip.decompress((data / "inputs" / f"{case['input']}.csv.gz").read_bytes()))
    ref_rows = _rows(data / case["output"])[1:]
    out = {}
    for code, v7 in codes.items():
        ref = [r for r in ref_rows if r[1] == v7]
        t_ref = np.array([float(r[0]) for r in ref])
        q_ref = np.array([[float(x) for x in r[2:6]] for r in ref])
        cal = str(data / case["calibration"]) if case["mode"] == "fixed" else None
        fused = fuse_input(FuseOptions(str(src), code, case["frame"], calibration=cal))
        h = list(fused.header)
        t = fused.table[:, h.index("t_s")]
        q = fused.table[:, [h.index(c) for c in ("qw", "qx", "qy", "qz")]]
        idx = np.clip(np.searchsorted(t, t_ref), 0, len(t) - 1)
        ours = np.where((np.abs(t[idx] - t_ref) < 1e-9)[:, None], q[idx], np.nan)
        d = np.nan_to_num(angle_deg(q_ref, ours), nan=180.0)
        keep = (np.arange(len(t_ref)) > 0) & (t_ref >= skip_s)
        out[code] = (float(np.median(d[keep])), float(np.percentile(d[keep], 99)))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "nxp_v7"))
    data = Path(ap.parse_args().data)
    meta = json.loads((data / "cases.json").read_text())
    codes = meta["algorithms"]
    print(f"goal per case and algorithm: median <= {meta['median_max_deg']} deg, p99 <= {meta['p99_max_deg']} deg")
    print("case".ljust(30) + "".join(c.rjust(16) for c in codes))
    worst = [0.0, 0.0]
    with tempfile.TemporaryDirectory() as tmp:
        for case in meta["cases"]:
            fig = case_figures(data, case, meta["skip_s"], codes, Path(tmp))
            print(case["case"].ljust(30) + "".join(f"{m:.4f}/{p:.4f}".rjust(16) for m, p in fig.values()))
            worst = [max(worst[0], *(m for m, _ in fig.values())), max(worst[1], *(p for _, p in fig.values()))]
    print(f"worst median {worst[0]:.2e} deg, worst p99 {worst[1]:.2e} deg (cells: median/p99 in degrees)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
