import sys
from pathlib import Path
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
import studio.fusion.kalman as km
from studio.fusion.kalman_offset import offset_share
FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
rec = []
orig = km.KalmanCore.close_block
def cb(self, blk):
    orig(self, blk)
    p = self.p
    rec.append((self.t_s, self.at_rest, offset_share(self.motion_g2, p.offset_motion_g, p.offset_motion_min_share), np.degrees(self.b[0]), np.degrees(self.tilt_err_rad)))
km.KalmanCore.close_block = cb
seq = tyrex.load_sequence(FOLDER, sys.argv[1])
tyrex.run_studio("kalman6", seq)
a = np.array(rec, dtype=float); a[:, 0] -= a[0, 0]
for s in range(40, 62, 1):
    w = (a[:, 0] >= s) & (a[:, 0] < s + 1)
    print(s, "rest %.2f share max %.3f b_x %.3f tilt innov max %.2f°" % (a[w, 1].mean(), a[w, 2].max(), a[w, 3][-1], a[w, 4].max()))
