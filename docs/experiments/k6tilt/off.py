import sys, json
from dataclasses import replace
from pathlib import Path
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
from studio.fusion import KalmanParams
FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
seq = tyrex.load_sequence(FOLDER, sys.argv[1])
p = replace(KalmanParams(), **(json.loads(sys.argv[2]) if len(sys.argv) > 2 else {}))
q, b = tyrex.run_studio("kalman6", seq, p)
t = seq["t_s"] - seq["t_s"][0]
q_ref, ok, tr = tyrex.reference_at(seq)
from benchmarks.tyrex import angle_deg
for s in (5, 10, 20, 30, 45, 60, 90, 120):
    i = np.searchsorted(t, s)
    print(s, "b dps", np.round(b[i], 3))
print(tyrex.score(q, seq, True))
