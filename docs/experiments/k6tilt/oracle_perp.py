"""kalman6 with the part of VQF 6D's offset across the current vertical (VQF's own attitude) taken off the gyro."""
import sys, json
from dataclasses import replace
from pathlib import Path
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
from studio.fusion import KalmanParams
from vqf import VQF as Vqf
FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
extra = json.loads(sys.argv[1]) if len(sys.argv) > 1 else {}
P = replace(KalmanParams(), **extra)
tot = {}
for n in tyrex.sequence_names(FOLDER):
    seq = tyrex.load_sequence(FOLDER, n)
    t = seq["t_s"]
    out = Vqf(float(np.median(np.diff(t)))).updateBatch(np.ascontiguousarray(np.radians(seq["gyro_dps"])),
        np.ascontiguousarray(seq["accel_g"] * tyrex.G))
    b = np.degrees(out["bias"])
    w, x, y, z = out["quat6D"].T  # board -> earth; vertical in board = third row of R
    v = np.column_stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    along = np.sum(b * v, 1)[:, None] * v
    r = [tyrex.evaluate("kalman6", seq, P)]
    for bb in (b - along, along):
        r.append(tyrex.evaluate("kalman6", dict(seq, gyro_dps=seq["gyro_dps"] - bb), P))
    r.append(tyrex.evaluate("vqf6d", seq, cache=Path("/tmp/tyrex_cache")))
    print(n.replace("_Nexus5", ""), " ".join("%.2f/%.2f" % (q["error"], q["tilt"]) for q in r), flush=True)
    for area in ("NoDist", "_Dist"):
        if area in n: tot.setdefault(area, []).append([[q["error"], q["tilt"]] for q in r])
for a, v in tot.items(): print(a, np.round(np.mean(v, 0), 3).tolist())
