"""tilt error time series decomposition: slow (<0.2 Hz) vs fast, kalman6 vs VQF6D, per walk."""
import json, sys, math
from dataclasses import replace
from pathlib import Path
import numpy as np
sys.path.insert(0, ".")
from benchmarks import tyrex
from studio.fusion import KalmanParams
from studio.rotations import quat_conj_np, quat_mul_np
from scipy.spatial.transform import Rotation
from scipy.signal import butter, filtfilt

FOLDER = tyrex.unpack(tyrex.DEFAULT_DATA, Path("/tmp/tyrex_cache"))
NAMES = tyrex.sequence_names(FOLDER)
sel = sys.argv[1] if len(sys.argv) > 1 else ""
extra = json.loads(sys.argv[2]) if len(sys.argv) > 2 else {}

def tilt_vec(q, seq):
    q_ref, ok, t = tyrex.reference_at(seq)
    ok = ok & (np.linalg.norm(q, axis=1) > 0.5)
    qe, qr = q[ok], q_ref[ok]
    d = tyrex.fitted_heading_rad(qe, qr)
    qc = quat_mul_np(np.repeat(tyrex._about_up(d), len(qe), axis=0), qe)
    e = quat_mul_np(qr, quat_conj_np(qc))  # world error
    rv = Rotation.from_quat(e[:, [1, 2, 3, 0]]).as_rotvec()
    return t[ok], np.degrees(rv[:, :2])

for n in NAMES:
    if sel not in n: continue
    seq = tyrex.load_sequence(FOLDER, n)
    qk, bk = tyrex.run_studio("kalman6", seq, replace(KalmanParams(), **extra))
    qv = tyrex.run_vqf(seq, Path("/tmp/tyrex_cache"))["vqf6d"]
    out = [n.replace("_Nexus5", "")]
    for q in (qk, qv):
        t, v = tilt_vec(q, seq)
        fs = 1 / np.median(np.diff(t))
        b, a = butter(2, 0.2 / (fs / 2))
        slow = filtfilt(b, a, v, axis=0)
        fast = v - slow
        out.append("tot %.2f slow %.2f fast %.2f mean(%+.2f,%+.2f)" % (
            np.sqrt((v**2).sum(1)).mean(), np.sqrt((slow**2).sum(1)).mean(), np.sqrt((fast**2).sum(1)).mean(), *v.mean(0)))
    print(" | ".join(out), flush=True)
