import sys
from pathlib import Path
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
from studio.fusion import make_estimator
FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
seq = tyrex.load_sequence(FOLDER, "Jakob_Nexus5_NoDist_Texting")
g = seq["gyro_dps"] + np.array([1.0, 0.0, 0.0])
est = make_estimator("kalman6", "Android")
res = est.update_batch(seq["t_s"], seq["accel_g"], g, None)
print("b_k dps", np.round(res.gyro_offset_dps[-1], 3), "b_t dps", np.round(np.degrees(est.core.b_t), 3))
print(tyrex.score(tyrex.enu_quat_from_frame_np("Android", res.quat_wxyz), seq, True))
