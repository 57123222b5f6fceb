"""The Kalman filters' gyro-offset rules: what tilt alone cannot observe (kalman6's tilt gain map), what motion may not teach it, and the offset's bound, with its reason.

Tilt measures the orientation error about the two horizontal axes only. Without a magnetometer, neither
the heading nor the gyro offset about the global vertical is observable, yet the tilt rows corrected
both through the cross-covariances that the offset's coupling −R·T builds as the board turns. A phone
carried walking reads its tilt a degree or two off for seconds at a time; held within ~10° of flat,
that became an offset about z of up to 2 °/s against a true ≈ 0 (tyrex's Jakob_Nexus5_NoDist_Texting,
Android's bias-compensated gyro) and the heading spun (63.5° mean error, VQF 6D 2.8°). The gain map
K' = M·K leaves both alone; the Joseph-form update keeps P right for any gain, so P still says the
vertical offset is unknown, and each board axis is still learnt whenever it lies off the vertical.

That left the horizontal axes, learnt from tilt errors that linear acceleration makes for seconds (a
swinging arm's centripetal pull, a gait's lean); as the phone turns they come round to the vertical and
the heading drifts: 1–3 °/s within 10 s of a walk, 13.9° mean on tyrex's clean walks against VQF 6D's
4.5°. So kalman6's tilt rows correct the offset only in the share the motion leaves (`offset_share`),
measured by the board's own |a| − 1 g (`motion_step`): 4.5° with it (docs/fusion.md), but never less than
a floor (offset_motion_min_share), so that an offset that is really there is still learnt in motion, slowly.
"""

from __future__ import annotations

import math

import numpy as np


def motion_step(mean_sq_g2: float, accel_sq_g2: float, T: float, tau_s: float) -> float:
    """The motion measure after one period: the mean square of |a| − 1 g (g²), first-order low-passed with
    time constant tau_s (the tilt low-pass's, accel_lpf_s); NaN before the first reading, which sets it.
    |a| − 1 g of a period's mean reading is a lower bound of the board's linear acceleration."""
    d = math.sqrt(accel_sq_g2) - 1.0
    if math.isnan(mean_sq_g2):
        return d * d
    a = 1.0 if tau_s <= 0.0 else min(1.0, max(0.0, T) / tau_s)
    return mean_sq_g2 + a * (d * d - mean_sq_g2)


def offset_share(mean_sq_g2: float, motion_g: float, min_share: float) -> float:
    """The share of the tilt rows' offset correction kept in motion: 1 / (1 + mean_sq_g2 / motion_g²), never
    below min_share (offset_motion_min_share); 1 when motion_g is 0 or the measure is not yet set.

    Why the floor: without it a walk's 0.1–0.3 g leave 1/400–1/3600 of the correction, so the offset learns
    only at rest, and how little it learns in motion depends on the square of how hard the person walks
    (tyrex's two subjects wanted offset_motion_g 0.005 and 0.01). A gyro's offset that is really there
    (VQF 6D learns 0.2–1 °/s in motion on those walks; it keeps learning in motion, slowly, with a bounded
    uncertainty) is then learnt min_share times as fast as by the full correction, whatever the motion."""
    if motion_g <= 0.0 or math.isnan(mean_sq_g2):
        return 1.0
    return max(min_share, 1.0 / (1.0 + mean_sq_g2 / (motion_g * motion_g)))


def motion_variance(mean_sq_g2: float, inflation: float) -> float:
    """kalman9's tilt variance added for motion (g² ≈ rad²): inflation · the motion measure (`motion_step`),
    0 before the measure is set. Unlike V7's inflation, which reads the low-passed vector's |a_lp| − 1 g, it
    reads the readings' own |a| − 1 g, which no attitude or offset error changes."""
    if inflation <= 0.0 or math.isnan(mean_sq_g2):
        return 0.0
    return inflation * mean_sq_g2


def tilt_gain_map(M: np.ndarray, up_board, share: float = 1.0) -> np.ndarray:
    """M (6×6, heading row already zero) with its offset block set to share·(I − v·vᵀ), v the global vertical
    in board axes: the tilt rows then correct no heading, no offset along v, and only `share` of the
    rest (`offset_share`). Rewritten in place."""
    v0, v1, v2 = up_board
    c = share
    M[3:6, 3:6] = ((c * (1.0 - v0 * v0), -c * v0 * v1, -c * v0 * v2), (-c * v1 * v0, c * (1.0 - v1 * v1), -c * v1 * v2),
                   (-c * v2 * v0, -c * v2 * v1, c * (1.0 - v2 * v2)))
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
