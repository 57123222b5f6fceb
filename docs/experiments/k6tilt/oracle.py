"""kalman6 tilt with VQF's offset (time-varying or final) taken off the gyro."""
import sys
from pathlib import Path
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
from vqf import VQF as Vqf
FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
tot = {}
for n in tyrex.sequence_names(FOLDER):
    seq = tyrex.load_sequence(FOLDER, n)
    t = seq["t_s"]
    out = Vqf(float(np.median(np.diff(t)))).updateBatch(np.ascontiguousarray(np.radians(seq["gyro_dps"])),
        np.ascontiguousarray(seq["accel_g"] * tyrex.G))
    b = np.degrees(out["bias"])
    r = [tyrex.evaluate("kalman6", seq)]
    for bb in (b, np.repeat(b[-1:], len(b), 0)):
        s2 = dict(seq, gyro_dps=seq["gyro_dps"] - bb)
        r.append(tyrex.evaluate("kalman6", s2))
    r.append(tyrex.evaluate("vqf6d", seq, cache=Path("/tmp/tyrex_cache")))
    print(n.replace("_Nexus5", ""), " ".join("%.2f/%.2f" % (x["error"], x["tilt"]) for x in r), "|b_end| %.2f" % np.linalg.norm(b[-1]), flush=True)
    for area in ("NoDist", "_Dist"):
        if area in n: tot.setdefault(area, []).append([[x["error"], x["tilt"]] for x in r])
for a, v in tot.items(): print(a, np.round(np.mean(v, 0), 3).tolist())
