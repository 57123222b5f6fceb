"""The Kalman filters' gyro-offset rules: what tilt alone cannot observe (kalman6's tilt gain map) and the offset's bound, with its reason.

Tilt measures the orientation error about the two horizontal axes only. Without a magnetometer, neither
the heading nor the gyro offset about the global vertical is observable, yet the tilt rows corrected
both through the cross-covariances that the offset's coupling −R·T builds as the board turns. A phone
carried walking reads its tilt a degree or two off for seconds at a time; held within ~10° of flat,
that became an offset about z of up to 2 °/s against a true ≈ 0 (tyrex's Jakob_Nexus5_NoDist_Texting,
Android's bias-compensated gyro) and the heading spun (63.5° mean error, VQF 6D 2.8°). The gain map
K' = M·K leaves both alone; the Joseph-form update keeps P right for any gain, so P still says the
vertical offset is unknown, and each board axis is still learnt whenever it lies off the vertical.
"""

from __future__ import annotations

import numpy as np


def tilt_gain_map(M: np.ndarray, up_board) -> np.ndarray:
    """M (6×6, heading row already zero) with its offset block set to I − v·vᵀ, v the global vertical in
    board axes: the tilt rows then correct no heading and no offset along v. Rewritten in place."""
    v0, v1, v2 = up_board
    M[3:6, 3:6] = ((1.0 - v0 * v0, -v0 * v1, -v0 * v2), (-v1 * v0, 1.0 - v1 * v1, -v1 * v2),
                   (-v2 * v0, -v2 * v1, 1.0 - v2 * v2))
    return M


def new_tilt_gain_map() -> np.ndarray:
    """The map's buffer: identity with the heading row zeroed (the offset block is set each period)."""
    M = np.eye(6)
    M[2, 2] = 0.0
    return M


def bounded(offset, limit):
    """(the offset held within ±limit per axis, the board axes "xyz" the bound held); any unit, same for both."""
    held = "".join(a for a, b in zip("xyz", offset) if not -limit <= b <= limit)
    return tuple(max(-limit, min(limit, b)) for b in offset), held


def limit_reason(held: str, limit_dps: float) -> str:
    """Why the offset estimate is held at its bound, in plain words ("" when no axis is held)."""
    if not held:
        return ""
    return (f"gyro offset estimate held at the ±{limit_dps:g} °/s limit on board axis {', '.join(held)} "
            f"(gyro_offset_max_dps, a gyro's zero-rate offset bound): the corrections push it further than a "
            f"gyro's offset can be, so the accelerometer or magnetometer readings disagree with the gyro "
            f"(motion, a disturbance, or an offset beyond the gyro's specification)")
