"""kalman6's tilt-row gain per period (K on δθx from the x row) on a walk; effective τ = T/K."""
import sys, json
from dataclasses import replace
from pathlib import Path
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
from studio.fusion import KalmanParams
from studio.fusion import error_state, kalman
import studio.fusion.kalman as km
km.COMPILED_MIN_PERIODS = 10**9
FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
rec = []
orig = error_state.ErrorStateFilter.update if hasattr(error_state, "ErrorStateFilter") else None
cls = [c for c in vars(error_state).values() if isinstance(c, type) and hasattr(c, "update") and hasattr(c, "take_error")][0]
orig = cls.update
def upd(self, idx, z, r_var, gain_map=None, coupling=None):
    if 0 in idx:
        i = idx.index(0)
        P = self.P
        rec.append((P[0, 0], r_var[i], P[3:6, 3:6].trace()))
    elif rec is not None:
        rec.append((np.nan, np.nan, self.P[3:6, 3:6].trace()))
    return orig(self, idx, z, r_var, gain_map, coupling)
cls.update = upd
extra = json.loads(sys.argv[2]) if len(sys.argv) > 2 else {}
for n in tyrex.sequence_names(FOLDER):
    if sys.argv[1] not in n: continue
    rec.clear()
    seq = tyrex.load_sequence(FOLDER, n)
    tyrex.run_studio("kalman6", seq, replace(KalmanParams(), **extra))
    a = np.array(rec)
    K = a[:, 0] / (a[:, 0] + a[:, 1])
    tau = 0.025 / K
    q = len(a) // 4
    print(n, "periods", len(a), "rejected %.1f%%" % (100 * np.isnan(K).mean()),
          "tau median by quarter", [round(float(np.nanmedian(tau[i*q:(i+1)*q])), 2) for i in range(4)],
          "sqrt R median %.4f" % np.sqrt(np.nanmedian(a[:, 1])), "offset sd dps %.3f" % np.degrees(np.sqrt(np.nanmedian(a[:, 2]) / 3)))
