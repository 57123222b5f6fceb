import sys
from pathlib import Path
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
import studio.fusion.kalman as km
FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
rec = []
orig = km.KalmanCore.close_block
def cb(self, blk):
    orig(self, blk); rec.append(self.motion_g2)
km.KalmanCore.close_block = cb
for n in tyrex.sequence_names(FOLDER):
    rec.clear()
    seq = tyrex.load_sequence(FOLDER, n)
    tyrex.run_studio("kalman6", seq)
    a = np.sqrt(np.array(rec[10:]))
    print(n.replace("_Nexus5", "").ljust(28), "rms |a|-1g (LP) percentiles 10/50/90 mg:", np.round(1000 * np.nanpercentile(a, [10, 50, 90])).astype(int))
