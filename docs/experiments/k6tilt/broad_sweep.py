"""kalman6 BROAD total RMSE (the phone_cv trials) for parameter sets on argv, VQF 6D beside."""
import json, sys
from dataclasses import replace
from pathlib import Path
from concurrent.futures import ProcessPoolExecutor
import numpy as np
sys.path.insert(0, ".")
from benchmarks import broad, broad_cv, phone_cv
from studio.fusion import KalmanParams
import studio.fusion.kalman_periods as _kp; _kp.COMPILED_MIN_PERIODS = 10**9
import studio.fusion.kalman_periods as _kp; _kp.COMPILED_MIN_PERIODS = 10**9
FILES = sorted(phone_cv.DEFAULT_BROAD.glob("*.mat"))
def task(args):
    f, sets = args
    tr = broad.load_trial(Path(f))
    out = []
    for p in sets:
        if p == "vqf6d":
            q = broad.run_reference("vqf6d", tr)[0]
        else:
            q, _ = broad.run_studio("kalman6", tr, broad_cv.FRAME, replace(KalmanParams(), **p))
        out.append(broad.errors(q, tr["quat"], tr["movement"], True)[0])
    return tr["name"], out
if __name__ == "__main__":
    sets = [json.loads(a) if a != "vqf6d" else a for a in sys.argv[1:]]
    with ProcessPoolExecutor(2) as ex:
        res = dict(ex.map(task, [(str(f), sets) for f in FILES]))
    for i, p in enumerate(sets):
        print(json.dumps(p), "BROAD %.3f" % np.mean([r[i] for r in res.values()]), flush=True)
    for n, r in sorted(res.items()): print(n, " ".join("%.2f" % x for x in r))
