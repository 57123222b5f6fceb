"""Diagnostic (not a candidate): the output tilt stage on the 24 tyrex walks fed VQF 6D's own gyro-offset estimate
instead of kalman6's, beside the stage with kalman6's; is the offset what is left of the tilt gap to VQF?

Needs /tmp/k6out (python benchmarks/k6out_proto.py base). Run from the repository root with PYTHONPATH=$PWD.
"""
import sys

import numpy as np

sys.path.insert(0, ".")
from benchmarks import k6out_proto as P, tyrex  # noqa: E402
from vqf import VQF  # noqa: E402

POINTS = ((2.0, 1.5, 1), (3.0, 3.0, 1), (2.0, 1.5, 2), (3.0, 3.0, 2))
rows = {}
for n, s, z in P.cached_walks():
    out = VQF(float(np.median(np.diff(s["t_s"])))).updateBatch(
        np.ascontiguousarray(np.radians(s["gyro_dps"])), np.ascontiguousarray(s["accel_g"] * P.G),
        np.ascontiguousarray(s["mag_ut"]))
    b_vqf = np.degrees(out["bias"])
    r = []
    for tau, lp, sec in POINTS:
        for b in (z["b6"], b_vqf):
            q = P.stage_output(z["t"], z["acc"], z["gyr"], b, z["q6"], tau, lp, lpf_sections=sec)
            r.append(tyrex.score(q, s, True))
    rows[n] = r
    print(n, " ".join(f"{x['tilt']:.2f}" for x in r), flush=True)
for area in ("_NoDist_", "_Dist_"):
    ns = [n for n in rows if area in n]
    k = 0
    for tau, lp, sec in POINTS:
        for who in ("kalman6's offset", "VQF's offset"):
            e = np.mean([rows[n][k]["error"] for n in ns]); t = np.mean([rows[n][k]["tilt"] for n in ns])
            print(f"{area.strip('_')} τ {tau} lp {lp} sections {sec} {who}: error {e:.2f} tilt {t:.2f}")
            k += 1
