"""phone_cv for kalman6 with the prototype fixed-tilt-gain points added, the Python path everywhere (the kernel lacks the prototype)."""
import sys
sys.path.insert(0, ".")
import studio.fusion.kalman_periods as kp
kp.COMPILED_MIN_PERIODS = 10 ** 9
from benchmarks import phone_cv
NEW = [{"kalman6_tilt_tau_s": t, "kalman6_tilt_offset_exp": e} for t, e in ((2.0, 0.5), (3.0, 0.5), (3.0, 0.75), (4.0, 0.5))]
NEW += [{"kalman6_tilt_tau_s": 3.0, "kalman6_tilt_offset_exp": 0.5, "offset_motion_min_share": 0.015}]
phone_cv.GRIDS["kalman6"] = phone_cv.GRIDS["kalman6"] + NEW
sys.exit(phone_cv.main(sys.argv[1:]))
