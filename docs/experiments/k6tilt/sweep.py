"""kalman6 tilt/error on the 24 tyrex walks for parameter sets given as JSON dicts on argv."""
import json, sys
from dataclasses import replace
from pathlib import Path
from concurrent.futures import ProcessPoolExecutor
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
from studio.fusion import KalmanParams

FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
NAMES = tyrex.sequence_names(FOLDER)

def task(args):
    name, sets = args
    seq = tyrex.load_sequence(FOLDER, name)
    out = []
    for p in sets:
        if p == "vqf6d":
            out.append(tyrex.evaluate("vqf6d", seq, cache=Path("/tmp/tyrex_cache")))
        else:
            out.append(tyrex.evaluate("kalman6", seq, replace(KalmanParams(), **p)))
    return name, out

if __name__ == "__main__":
    sets = [json.loads(a) if a != "vqf6d" else a for a in sys.argv[1:]]
    with ProcessPoolExecutor(2) as ex:
        res = dict(ex.map(task, [(n, sets) for n in NAMES]))
    for i, p in enumerate(sets):
        row = []
        for area in ("NoDist", "_Dist"):
            ns = [n for n in NAMES if area in n]
            e = np.mean([res[n][i]["error"] for n in ns]); t = np.mean([res[n][i]["tilt"] for n in ns])
            row.append(f"{e:.3f}/{t:.3f}")
        sw = np.mean([res[n][i]["tilt"] for n in NAMES if "Swinging" in n])
        print(json.dumps(p), "clean", row[0], "dist", row[1], "swing tilt %.2f" % sw, flush=True)
    json.dump({"sets": sets, "res": res}, open("/tmp/k6tilt/last_sweep.json", "w"))
