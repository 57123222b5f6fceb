"""Orientation estimators (the NXP set; VQF and x-io Fusion as references) in the NED, Android and Win8 frames.

`make_estimator(name, frame)` returns an object with `name`, `frame`, `update(sample) -> Orientation |
None` (None until it has what it needs), `update_batch(t_s, accel_g, gyro_dps, mag_ut, pressure_pa,
temperature_c) -> BatchResult` (offline, same math) and `reset()`. Names are the studio's (altitude,
tilt, compass2d, gyro, ecompass, kalman6, kalman9); NXP codes (1DOF_P_BASIC, Q3, Q3M, Q3G, Q6MA,
Q6AG, Q9 and the V7 names such as 9DOF_GBY_KALMAN) are aliases. The reference algorithms vqf, vqf6d,
fusion and fusion6d run the `vqf` and `imufusion` packages' own code (studio/fusion/reference.py); they
have no NXP code. See docs/fusion.md.
"""

from __future__ import annotations

from studio.fusion.altitude import Altitude
from studio.fusion.compass2d import Compass2d
from studio.fusion.ecompass import ECompass
from studio.fusion.estimator import BatchResult
from studio.fusion.frames import FRAMES, check_frame
from studio.fusion.gyro import GyroIntegrator
from studio.fusion.kalman import Kalman6, Kalman9, KalmanParams
from studio.fusion.reference import Fusion6, Fusion9, ReferenceParams, Vqf6, Vqf9
from studio.fusion.tilt import Tilt

ALGORITHMS: dict[str, type] = {
    "altitude": Altitude,
    "tilt": Tilt,
    "compass2d": Compass2d,
    "gyro": GyroIntegrator,
    "ecompass": ECompass,
    "kalman6": Kalman6,
    "kalman9": Kalman9,
    # reference algorithms: the libraries' own code (VQF, x-io Fusion), not NXP's
    "vqf": Vqf9,
    "vqf6d": Vqf6,
    "fusion": Fusion9,
    "fusion6d": Fusion6,
}
ALIASES: dict[str, str] = {
    "1DOF_P_BASIC": "altitude", "Q1P": "altitude",
    "Q3": "tilt", "3DOF_G_BASIC": "tilt",
    "Q3M": "compass2d", "3DOF_B_BASIC": "compass2d",
    "Q3G": "gyro", "3DOF_Y_BASIC": "gyro",
    "Q6MA": "ecompass", "6DOF_GB_BASIC": "ecompass",
    "Q6AG": "kalman6", "6DOF_GY_KALMAN": "kalman6",
    "Q9": "kalman9", "9DOF_GBY_KALMAN": "kalman9",
    # the reference algorithms' other spellings (benchmarks/broad.py used the package names)
    "vqf9d": "vqf", "imufusion": "fusion", "imufusion9d": "fusion", "fusion9d": "fusion",
    "imufusion6d": "fusion6d",
}
REFERENCE_ALGORITHMS = ("vqf", "vqf6d", "fusion", "fusion6d")
"""The algorithms that run another library's code (no NXP code, no entry in NXP_CODES)."""
NXP_CODES: dict[str, str] = {"altitude": "1DOF_P_BASIC", "tilt": "Q3", "compass2d": "Q3M", "gyro": "Q3G",
                             "ecompass": "Q6MA", "kalman6": "Q6AG", "kalman9": "Q9"}

__all__ = ["ALGORITHMS", "ALIASES", "FRAMES", "NXP_CODES", "REFERENCE_ALGORITHMS", "BatchResult", "KalmanParams",
           "ReferenceParams", "canonical_algorithm", "canonical_frame", "make_estimator"]


def canonical_algorithm(name: str) -> str:
    """The studio name for `name` (studio name or NXP alias, case-insensitive); ValueError if unknown."""
    low = str(name).lower()
    for k in ALGORITHMS:
        if k == low:
            return k
    for alias, target in ALIASES.items():
        if alias.lower() == low:
            return target
    raise ValueError(f"unknown algorithm {name!r}; choose one of {', '.join(ALGORITHMS)} "
                     f"(or an NXP code: {', '.join(NXP_CODES.values())})")


def canonical_frame(frame: str) -> str:
    """The canonical spelling of a frame name (NED, Android, Win8; case-insensitive); ValueError if unknown."""
    return check_frame(frame)


def make_estimator(name: str, frame: str = "NED", **params):
    """A fresh estimator `name` presenting its output in `frame` (keyword params go to its constructor)."""
    return ALGORITHMS[canonical_algorithm(name)](frame=check_frame(frame), **params)
