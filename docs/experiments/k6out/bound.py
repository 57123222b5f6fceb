"""The floor of any output tilt stage on the 24 tyrex walks: each filter's heading kept, the truth's inclination
(the motion-capture reference's) put in its place, error by the walks' protocol (6-D one fitted heading offset,
9-D the declination). Needs /tmp/k6out (python benchmarks/k6out_proto.py base); run from the repository root
with PYTHONPATH=$PWD.
"""
import sys

import numpy as np

sys.path.insert(0, ".")
from benchmarks import k6out_proto as P, tyrex  # noqa: E402

rows = {}
for n, s, z in P.cached_walks():
    q_ref, ok, _ = tyrex.reference_at(s)
    r = {}
    for name, key, six in (("kalman6", "q6", True), ("kalman9", "q9", False), ("vqf6d", "v6", True),
                           ("vqf9d", "v9", False)):
        q = P.heading_onto(np.nan_to_num(z[key]), q_ref)  # truth's inclination outside the window is unused
        r[name] = (tyrex.score(z[key], s, six)["error"], tyrex.score(q, s, six)["error"])
    rows[n] = r
for area in ("_NoDist_", "_Dist_"):
    ns = [n for n in rows if area in n]
    for a in ("kalman6", "vqf6d", "kalman9", "vqf9d"):
        e, b = (np.mean([rows[n][a][k] for n in ns]) for k in (0, 1))
        print(f"{area.strip('_')} {a}: error {e:.2f}, with the true inclination {b:.2f}")
