"""kalman6 on VQF-debiased gyro (VQF's time-varying offset), parameter sets on argv: tilt per area."""
import sys, json
from dataclasses import replace
from pathlib import Path
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
from studio.fusion import KalmanParams
from vqf import VQF as Vqf
FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
sets = [json.loads(a) for a in sys.argv[1:]]
tot = {}
for n in tyrex.sequence_names(FOLDER):
    seq = tyrex.load_sequence(FOLDER, n)
    t = seq["t_s"]
    out = Vqf(float(np.median(np.diff(t)))).updateBatch(np.ascontiguousarray(np.radians(seq["gyro_dps"])),
        np.ascontiguousarray(seq["accel_g"] * tyrex.G))
    b = np.degrees(out["bias"]); w, x, y, z = out["quat6D"].T; v = np.column_stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]); s2 = dict(seq, gyro_dps=seq["gyro_dps"] - (b - np.sum(b * v, 1)[:, None] * v))
    r = [tyrex.evaluate("kalman6", s2, replace(KalmanParams(), **p)) for p in sets]
    for area in ("NoDist", "_Dist"):
        if area in n: tot.setdefault(area, []).append([q["tilt"] for q in r])
    if "Swing" in n: tot.setdefault("Swing", []).append([q["tilt"] for q in r])
for i, p in enumerate(sets): print(json.dumps(p), {a: round(float(np.mean(v, 0)[i]), 3) for a, v in tot.items()})
