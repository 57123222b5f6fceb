"""Orientation estimators (the studio's own; VQF and x-io Fusion as references) in the NED, Android and Win8 frames.

`make_estimator(name, frame)` returns an object with `name`, `frame`, `update(sample) -> Orientation |
None` (None until it has what it needs), `update_batch(t_s, accel_g, gyro_dps, mag_ut, pressure_pa,
temperature_c) -> BatchResult` (offline, same math) and `reset()`. Names are the studio's (altitude,
tilt, compass2d, gyro, ecompass, kalman6, kalman9): the studio's filters, NXP's structure with the
studio's own handling and tuning. NXP's algorithms as NXP's code computes them (Q3, Q3M, Q3G, Q6MA,
Q6AG, Q9 and the V7 names such as 9DOF_GBY_KALMAN) are studio.fusion.nxp_v7: `studio fuse` runs them
as a batch, `make_estimator("Q9")` gives the live estimator (same steps); no NXP name aliases a studio
filter. The reference algorithms vqf, vqf6d, fusion and fusion6d run the `vqf` and `imufusion` packages' own code (studio/fusion/reference.py). See docs/fusion.md.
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
    # the reference algorithms' other spellings (benchmarks/broad.py used the package names)
    "vqf9d": "vqf", "imufusion": "fusion", "imufusion9d": "fusion", "fusion9d": "fusion",
    "imufusion6d": "fusion6d",
}
REFERENCE_ALGORITHMS = ("vqf", "vqf6d", "fusion", "fusion6d")
"""The algorithms that run another library's code."""
NXP_ALGORITHMS: dict[str, str] = {"Q3": "3DOF_G_BASIC", "Q3M": "3DOF_B_BASIC", "Q3G": "3DOF_Y_BASIC",
                                  "Q6MA": "6DOF_GB_BASIC", "Q6AG": "6DOF_GY_KALMAN", "Q9": "9DOF_GBY_KALMAN"}
"""NXP V7.20's algorithms (packet code → V7 name), computed as NXP's code does (studio.fusion.nxp_v7)."""

LIVE_ALGORITHMS: tuple[str, ...] = (*NXP_ALGORITHMS, *ALGORITHMS)
"""Every estimator the live pipeline runs: NXP's as on the board (studio.fusion.nxp_v7.stream), the studio's, the references."""

__all__ = ["ALGORITHMS", "ALIASES", "FRAMES", "LIVE_ALGORITHMS", "NXP_ALGORITHMS", "REFERENCE_ALGORITHMS", "BatchResult", "KalmanParams",
           "ReferenceParams", "canonical_algorithm", "canonical_frame", "make_estimator"]


def canonical_algorithm(name: str) -> str:
    """The name of `name` (case-insensitive): a studio or reference name (or a reference's other spelling),
    or NXP's packet code for an NXP name (Q3 … Q9, V7 names: NXP's own algorithm, never a studio
    filter); ValueError if unknown."""
    low = str(name).lower()
    for k in ALGORITHMS:
        if k == low:
            return k
    for alias, target in ALIASES.items():
        if alias.lower() == low:
            return target
    for code, v7 in NXP_ALGORITHMS.items():
        if low in (code.lower(), v7.lower()):
            return code
    raise ValueError(f"unknown algorithm {name!r}; choose one of {', '.join(LIVE_ALGORITHMS)}")


def canonical_frame(frame: str) -> str:
    """The canonical spelling of a frame name (NED, Android, Win8; case-insensitive); ValueError if unknown."""
    return check_frame(frame)


def make_estimator(name: str, frame: str = "NED", **params):
    """A fresh estimator `name` presenting its output in `frame` (keyword params go to its constructor)."""
    name = canonical_algorithm(name)
    if name in NXP_ALGORITHMS:
        from studio.fusion.nxp_v7.stream import NxpV7Estimator  # numba's import waits until an NXP one is made

        return NxpV7Estimator(name, frame=check_frame(frame), **params)
    return ALGORITHMS[name](frame=check_frame(frame), **params)
