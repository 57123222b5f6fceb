"""The phone_offset tests' bounce and in-motion offset, for the prototype points (shippability)."""
import sys
sys.path.insert(0, ".")
import numpy as np
from dataclasses import replace
from studio.fusion import KalmanParams, make_estimator
from tests.test_fusion_algorithms import synth
from tests.test_phone_offset import carried
pts = [{}, {"kalman6_tilt_tau_s": 3.0, "kalman6_tilt_offset_exp": 0.5}, {"kalman6_tilt_tau_s": 3.0, "kalman6_tilt_offset_exp": 0.75},
       {"kalman6_tilt_tau_s": 2.0, "kalman6_tilt_offset_exp": 0.5}, {"kalman6_tilt_tau_s": 4.0, "kalman6_tilt_offset_exp": 0.5}]
d0 = synth(60.0, seed=3, bias_dps=(0.0, 0.0, 0.0), rest_s=0.0); a0 = carried(d0)
bias = np.array([1.0, 0.0, 0.0]); d1 = synth(180.0, seed=3, bias_dps=tuple(bias), rest_s=0.0); a1 = carried(d1)
last = d1["t"] > d1["t"][-1] - 20.0
for p in pts:
    P = replace(KalmanParams(), **p)
    w = np.nanmax(np.abs(make_estimator("kalman6", "Android", params=P).update_batch(d0["t"], a0, d0["gyr"], d0["mag"]).gyro_offset_dps))
    b = make_estimator("kalman6", "Android", params=P).update_batch(d1["t"], a1, d1["gyr"], d1["mag"]).gyro_offset_dps
    print(p, "bounce false offset %.3f dps (< 0.1)" % w, "1 dps in motion, error at the end %.3f (< 0.9)" % np.mean(np.linalg.norm(b[last] - bias, axis=1)), flush=True)
