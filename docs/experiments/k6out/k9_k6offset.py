"""Diagnostic (not a candidate): the output tilt stage behind kalman9 (τ 1.5 s, low-pass 1.5 s) fed kalman9's own
gyro-offset estimate, then kalman6's (kalman6's motion share keeps its offset off the walks' accelerations), on the
24 tyrex walks. Needs /tmp/k6out (python benchmarks/k6out_proto.py base); run from the repository root with
PYTHONPATH=$PWD.
"""
import sys

import numpy as np

sys.path.insert(0, ".")
from benchmarks import k6out_proto as P, tyrex  # noqa: E402

rows = {}
for n, s, z in P.cached_walks():
    rows[n] = [tyrex.score(P.stage_output(z["t"], z["acc"], z["gyr"], z[b], z["q9"], 1.5, 1.5), s, False)
               for b in ("b9", "b6")]
for area in ("_NoDist_", "_Dist_"):
    ns = [n for n in rows if area in n]
    for k, who in enumerate(("kalman9's offset", "kalman6's offset")):
        print(f"{area.strip('_')} {who}: error {np.mean([rows[n][k]['error'] for n in ns]):.2f}, "
              f"tilt {np.mean([rows[n][k]['tilt'] for n in ns]):.2f}")
