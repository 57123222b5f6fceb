"""kalman6 on the 24 tyrex walks with VQF 6D's gyro offset (or a part of it) taken off the gyro first.

    python oracle.py offsets ['{"param": value}']   # per walk: kalman6, minus VQF's offset as it goes, minus
                                                    #   its final offset, minus the part across the vertical,
                                                    #   minus the part along it, VQF 6D (error / tilt, °)
    python oracle.py tilt all|across '{...}' ...     # per area: kalman6's tilt for each parameter set, on the
                                                    #   gyro less VQF's offset (all of it, or across the vertical)
Run from the repository root with PYTHONPATH=$PWD.
"""
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, ".")
from benchmarks import tyrex  # noqa: E402
from studio.fusion import KalmanParams  # noqa: E402
from vqf import VQF as Vqf  # noqa: E402

CACHE = Path("/tmp/tyrex_cache")
FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, CACHE)


def vqf_offset(seq):
    """VQF 6D's offset estimate (°/s, board axes) and its board-frame vertical, sample by sample."""
    out = Vqf(float(np.median(np.diff(seq["t_s"])))).updateBatch(
        np.ascontiguousarray(np.radians(seq["gyro_dps"])), np.ascontiguousarray(seq["accel_g"] * tyrex.G))
    w, x, y, z = out["quat6D"].T  # board -> earth: the vertical in board axes is R's third row
    v = np.column_stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    return np.degrees(out["bias"]), v


def along(b, v):
    return np.sum(b * v, 1)[:, None] * v


def minus(seq, b):
    return dict(seq, gyro_dps=seq["gyro_dps"] - b)


def offsets(params):
    tot = {}
    for n in tyrex.sequence_names(FOLDER):
        seq = tyrex.load_sequence(FOLDER, n)
        b, v = vqf_offset(seq)
        gyros = [seq, minus(seq, b), minus(seq, np.repeat(b[-1:], len(b), 0)), minus(seq, b - along(b, v)),
                 minus(seq, along(b, v))]
        r = [tyrex.evaluate("kalman6", s, params) for s in gyros] + [tyrex.evaluate("vqf6d", seq, cache=CACHE)]
        print(n.replace("_Nexus5", ""), " ".join("%.2f/%.2f" % (q["error"], q["tilt"]) for q in r),
              "|b_end| %.2f" % np.linalg.norm(b[-1]), flush=True)
        for area in ("NoDist", "_Dist"):
            if area in n:
                tot.setdefault(area, []).append([[q["error"], q["tilt"]] for q in r])
    for a, v in tot.items():
        print(a, np.round(np.mean(v, 0), 3).tolist())


def tilt(part, sets):
    tot = {}
    for n in tyrex.sequence_names(FOLDER):
        seq = tyrex.load_sequence(FOLDER, n)
        b, v = vqf_offset(seq)
        s2 = minus(seq, b if part == "all" else b - along(b, v))
        r = [tyrex.evaluate("kalman6", s2, replace(KalmanParams(), **p)) for p in sets]
        for key in ("NoDist", "_Dist", "Swing"):
            if key in n:
                tot.setdefault(key, []).append([q["tilt"] for q in r])
    for i, p in enumerate(sets):
        print(json.dumps(p), {a: round(float(np.mean(v, 0)[i]), 3) for a, v in tot.items()})


if __name__ == "__main__":
    if sys.argv[1] == "offsets":
        offsets(replace(KalmanParams(), **(json.loads(sys.argv[2]) if len(sys.argv) > 2 else {})))
    else:
        tilt(sys.argv[2], [json.loads(a) for a in sys.argv[3:]])
