"""The output tilt stage: the Kalman filters' inclination replaced by one relaxed toward the accelerometer at a fixed time constant, their heading kept.

Why: on a walking phone kalman6 corrects its tilt 3–7 times as fast as VQF (the gyro offset it cannot learn in
motion keeps its uncertainty, and that speeds the tilt rows), and every way of slowing the filter itself changed
what its offset learns and moved the heading (docs/fusion.md, "Why kalman6's tilt trails VQF 6D's"). The stage
leaves the filter exactly as it is and only reads it: nothing is fed back.

  * q_g, a strapdown pose (board → ENU) integrating the gyro minus the filter's own offset estimate of that
    sample; it starts at the filter's first pose;
  * the accelerometer turned into q_g's frame and low-passed there (first order, lpf_s), so that the low-pass
    sees gravity standing still while the board turns and averages a walker's accelerations out;
  * q_c, an inclination correction about horizontal axes that turns the low-passed vector toward the vertical
    by 1 − e^(−dt/τ) of the angle at each sample: a first-order relaxation with the fixed time constant τ;
  * the output q_out = twist_z(q_filter ⊗ q_t⁻¹) ⊗ q_t, q_t = q_c ⊗ q_g: q_out and q_filter differ by a turn
    about a horizontal axis only, so q_out has the filter's heading and the stage's inclination.

The idea of a fixed τ on an accelerometer low-passed in a quasi-inertial frame is VQF's (D. Laidig, T. Seel,
"VQF: Highly accurate IMU orientation estimation with bias estimation and magnetic disturbance rejection",
Information Fusion 91, 2023); the code is ours. Chosen in phone_cv's folds (benchmarks/k6out_proto.py: all 13
folds pick kalman6 τ 2 s, kalman9 τ 1.5 s, low-pass 1.5 s; docs/fusion.md, "An output tilt stage").

`stage_step` and `stage_output` use only `math` and the state's indexing, so the live path runs them as Python
on a list and the batch kernel (`stage_rows`) compiles the same source: the two agree to rounding.
"""

from __future__ import annotations

import math

import numpy as np

from studio.fusion.compiled import HAS_NUMBA, jit

MAX_ACCEL_G = 32.0
"""A specific force beyond this (g) is no reading for the stage: past any MEMS accelerometer's range."""
MAX_RATE_RAD_S = 100.0
"""A rate beyond this (rad/s, 5730 °/s) turns nothing: past any MEMS gyro's range."""
COMPILED_MIN_ROWS = 50_000
"""Rows from which a batch runs the compiled `stage_rows`: loading its cached kernel (≈ 0.7 s) costs about as much
as `follow` on this many rows in Python (7–12 µs each)."""
STATE_LEN = 12
"""q_g (w, x, y, z), q_c (w, x, y, z), the low-passed specific force in q_g's frame (g), the phase: 0 not started,
1 started without a low-passed reading yet, 2 running."""
_RAD = math.pi / 180.0


def new_state() -> list[float]:
    """A stage that has not started (phase 0)."""
    return [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def stage_start(s, qw: float, qx: float, qy: float, qz: float) -> None:
    """Starts the stage at the filter's pose (board → ENU): q_g = that pose, no correction yet."""
    s[0], s[1], s[2], s[3] = qw, qx, qy, qz
    s[4], s[5], s[6], s[7] = 1.0, 0.0, 0.0, 0.0
    s[11] = 1.0


def stage_step(s, dt_s: float, ax: float, ay: float, az: float, has_acc: bool, wx: float, wy: float, wz: float,
               tau_s: float, lpf_s: float, push_g: float, qw: float, qx: float, qy: float, qz: float) -> None:
    """One sample: q_g turned by the offset-free rate (wx, wy, wz, rad/s, board axes) over dt_s, the specific
    force (ax, ay, az, g, board axes; has_acc False: no reading) low-passed in q_g's frame, the inclination
    relaxed toward it with time constant tau_s (s). dt_s 0 (the first sample, a repeated or backward time)
    moves nothing but may take the first reading. While the low-passed vector, seen through the stage's
    inclination, is more than push_g (g) from 1 g straight up (a push the low-pass cannot average out), the
    stage takes the filter's inclination (q: the filter's pose, board → ENU), whose accelerometer rows are
    inflated against exactly that."""
    gw, gx, gy, gz = s[0], s[1], s[2], s[3]
    if has_acc and not ax * ax + ay * ay + az * az < MAX_ACCEL_G * MAX_ACCEL_G:
        has_acc = False  # beyond any accelerometer's range (or not finite): not a reading to low-pass
    rx, ry, rz = wx * dt_s, wy * dt_s, wz * dt_s
    a = math.sqrt(rx * rx + ry * ry + rz * rz)
    if dt_s > 0.0 and a <= MAX_RATE_RAD_S * dt_s:  # an absurd rate (or NaN) turns nothing
        if a < 1e-12:
            dw, k = 1.0, 0.5
        else:
            dw, k = math.cos(0.5 * a), math.sin(0.5 * a) / a
        dx, dy, dz = k * rx, k * ry, k * rz
        gw, gx, gy, gz = (gw * dw - gx * dx - gy * dy - gz * dz, gw * dx + gx * dw + gy * dz - gz * dy,
                          gw * dy - gx * dz + gy * dw + gz * dx, gw * dz + gx * dy - gy * dx + gz * dw)
        n = math.sqrt(gw * gw + gx * gx + gy * gy + gz * gz)
        gw, gx, gy, gz = gw / n, gx / n, gy / n, gz / n
        s[0], s[1], s[2], s[3] = gw, gx, gy, gz
    if has_acc:
        # the reading in q_g's frame: R(q_g)·a
        vx = (1 - 2 * (gy * gy + gz * gz)) * ax + 2 * (gx * gy - gw * gz) * ay + 2 * (gx * gz + gw * gy) * az
        vy = 2 * (gx * gy + gw * gz) * ax + (1 - 2 * (gx * gx + gz * gz)) * ay + 2 * (gy * gz - gw * gx) * az
        vz = 2 * (gx * gz - gw * gy) * ax + 2 * (gy * gz + gw * gx) * ay + (1 - 2 * (gx * gx + gy * gy)) * az
        if s[11] < 2.0:
            s[8], s[9], s[10] = vx, vy, vz
            s[11] = 2.0
        elif dt_s > 0.0:
            k = 1.0 - math.exp(-dt_s / lpf_s)
            s[8] += k * (vx - s[8])
            s[9] += k * (vy - s[9])
            s[10] += k * (vz - s[10])
    if s[11] < 2.0:
        return
    cw, cx, cy, cz = s[4], s[5], s[6], s[7]
    lx, ly, lz = s[8], s[9], s[10]
    # the low-passed vector seen through the correction, R(q_c)·lp
    vx = (1 - 2 * (cy * cy + cz * cz)) * lx + 2 * (cx * cy - cw * cz) * ly + 2 * (cx * cz + cw * cy) * lz
    vy = 2 * (cx * cy + cw * cz) * lx + (1 - 2 * (cx * cx + cz * cz)) * ly + 2 * (cy * cz - cw * cx) * lz
    vz = 2 * (cx * cz - cw * cy) * lx + 2 * (cy * cz + cw * cx) * ly + (1 - 2 * (cx * cx + cy * cy)) * lz
    if push_g > 0.0 and vx * vx + vy * vy + (vz - 1.0) * (vz - 1.0) > push_g * push_g:
        # q_c = the swing of r = q ⊗ q_g⁻¹ (r without its turn about z), so that q_c ⊗ q_g has q's inclination
        rw, rx = qw * gw + qx * gx + qy * gy + qz * gz, -qw * gx + qx * gw - qy * gz + qz * gy
        ry, rz = -qw * gy + qx * gz + qy * gw - qz * gx, -qw * gz - qx * gy + qy * gx + qz * gw
        n = math.sqrt(rw * rw + rz * rz)
        if n > 1e-9:
            c, t = rw / n, rz / n
            s[4], s[5], s[6], s[7] = c * rw + t * rz, c * rx + t * ry, c * ry - t * rx, 0.0
        return
    if dt_s <= 0.0:
        return
    # turning about v × z (horizontal) by a positive angle brings v toward the vertical
    hx, hy = vy, -vx
    sn = math.sqrt(hx * hx + hy * hy)
    if sn < 1e-12:
        return
    ang = math.atan2(sn, vz) * (1.0 - math.exp(-dt_s / tau_s))
    k = math.sin(0.5 * ang) / sn
    dw, dx, dy = math.cos(0.5 * ang), k * hx, k * hy
    cw, cx, cy, cz = (dw * cw - dx * cx - dy * cy, dw * cx + dx * cw + dy * cz,
                      dw * cy - dx * cz + dy * cw, dw * cz + dx * cy - dy * cx)
    n = math.sqrt(cw * cw + cx * cx + cy * cy + cz * cz)
    s[4], s[5], s[6], s[7] = cw / n, cx / n, cy / n, cz / n


def stage_output(s, qw: float, qx: float, qy: float, qz: float):
    """The output pose (w, x, y, z): the stage's inclination under the filter's pose's heading."""
    cw, cx, cy, cz = s[4], s[5], s[6], s[7]
    gw, gx, gy, gz = s[0], s[1], s[2], s[3]
    tw, tx, ty, tz = (cw * gw - cx * gx - cy * gy - cz * gz, cw * gx + cx * gw + cy * gz - cz * gy,
                      cw * gy - cx * gz + cy * gw + cz * gx, cw * gz + cx * gy - cy * gx + cz * gw)
    # r = q_filter ⊗ q_t⁻¹; its twist about the world z keeps only w and z
    rw = qw * tw + qx * tx + qy * ty + qz * tz
    rz = -qw * tz - qx * ty + qy * tx + qz * tw
    n = math.sqrt(rw * rw + rz * rz)
    if n < 1e-9:  # the two poses half a turn apart about a horizontal axis: no heading to carry over
        return qw, qx, qy, qz
    rw, rz = rw / n, rz / n
    return rw * tw - rz * tz, rw * tx - rz * ty, rw * ty + rz * tx, rw * tz + rz * tw


_step = jit(stage_step)
_start = jit(stage_start)
_output = jit(stage_output)


@jit
def stage_rows(s, dt_s, acc_g, acc_ok, gyro_dps, gyro_ok, offset_rad_s, q_enu, tau_s, lpf_s, push_g, out):
    """`TiltStage.follow` over rows, in place: out (n, 4) the output poses (NaN where q_enu is), s the state
    afterwards. A NaN pose row stops the stage; the next pose starts it again. The gyro rate is held between
    readings, as the filters hold it."""
    rx = ry = rz = 0.0
    rate_seen = False
    for i in range(len(dt_s)):
        if gyro_ok[i]:
            rx, ry, rz = gyro_dps[i, 0] * _RAD, gyro_dps[i, 1] * _RAD, gyro_dps[i, 2] * _RAD
            rate_seen = True
        qw, qx, qy, qz = q_enu[i, 0], q_enu[i, 1], q_enu[i, 2], q_enu[i, 3]
        if not (qw == qw):
            s[11] = 0.0
            out[i, 0] = out[i, 1] = out[i, 2] = out[i, 3] = np.nan
            continue
        dt = dt_s[i]
        if s[11] == 0.0:
            _start(s, qw, qx, qy, qz)
            dt = 0.0
        wx = wy = wz = 0.0
        if rate_seen:
            wx, wy, wz = rx - offset_rad_s[i, 0], ry - offset_rad_s[i, 1], rz - offset_rad_s[i, 2]
        _step(s, dt, acc_g[i, 0], acc_g[i, 1], acc_g[i, 2], acc_ok[i], wx, wy, wz, tau_s, lpf_s, push_g,
              qw, qx, qy, qz)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _output(s, qw, qx, qy, qz)


class TiltStage:
    """One filter's output tilt stage (tau_s 0: off, the filter's pose passes through unchanged)."""

    def __init__(self, tau_s: float, lpf_s: float, push_g: float) -> None:
        self.tau_s, self.lpf_s, self.push_g = float(tau_s), float(lpf_s), float(push_g)
        self.state = new_state()

    @classmethod
    def of_filter(cls, params, use_mag: bool) -> "TiltStage":
        """kalman9's stage (use_mag) or kalman6's, from KalmanParams' tilt_stage_* fields."""
        return cls(params.tilt_stage_9d_s if use_mag else params.tilt_stage_6d_s, params.tilt_stage_lpf_s,
                   params.tilt_stage_push_g)

    @property
    def on(self) -> bool:
        return self.tau_s > 0.0

    def follow(self, dt_s: float, accel_g, rate_rad_s, offset_rad_s, q_enu):
        """The output pose for this sample: accel_g (g, board axes) or None, rate_rad_s the held gyro rate
        (rad/s, board axes) or None, offset_rad_s the filter's offset now, q_enu its pose (board → ENU)."""
        if not self.on:
            return q_enu
        s = self.state
        if s[11] == 0.0:
            stage_start(s, *q_enu)
            dt_s = 0.0
        w = ((rate_rad_s[0] - offset_rad_s[0], rate_rad_s[1] - offset_rad_s[1], rate_rad_s[2] - offset_rad_s[2])
             if rate_rad_s is not None else (0.0, 0.0, 0.0))
        a = accel_g if accel_g is not None else (0.0, 0.0, 0.0)
        stage_step(s, dt_s, a[0], a[1], a[2], accel_g is not None, w[0], w[1], w[2], self.tau_s, self.lpf_s,
                   self.push_g, *q_enu)
        return stage_output(s, *q_enu)

    def over(self, dt_s, accel, gyro, compiled: bool | None = None):
        """`rows` with a batch's inputs bound: the (q_enu, offset_rad_s) → poses callable `row_outputs` takes."""
        return lambda q_enu, offset_rad_s: self.rows(dt_s, accel, gyro, offset_rad_s, q_enu, compiled)

    def rows(self, dt_s, accel, gyro, offset_rad_s: np.ndarray, q_enu: np.ndarray,
             compiled: bool | None = None) -> np.ndarray:
        """`follow` over a batch's rows (accel, gyro: (values, usable) pairs in g and °/s); the state carries on.
        compiled: True the compiled `stage_rows`, False `follow` row by row, None compiled from
        `COMPILED_MIN_ROWS` rows on (the filters' `compiled` flag)."""
        if not self.on:
            return q_enu
        if not (compiled or (compiled is None and HAS_NUMBA and len(q_enu) >= COMPILED_MIN_ROWS)):
            return self._rows_python(dt_s, accel, gyro, offset_rad_s, q_enu)
        out = np.empty_like(q_enu)
        s = np.asarray(self.state, dtype=float)
        stage_rows(s, np.ascontiguousarray(dt_s, dtype=float), np.ascontiguousarray(np.nan_to_num(accel[0])),
                   np.ascontiguousarray(accel[1]), np.ascontiguousarray(np.nan_to_num(gyro[0])),
                   np.ascontiguousarray(gyro[1]), np.ascontiguousarray(np.nan_to_num(offset_rad_s)),
                   np.ascontiguousarray(q_enu, dtype=float), self.tau_s, self.lpf_s, self.push_g, out)
        self.state = s.tolist()
        return out

    def _rows_python(self, dt_s, accel, gyro, offset_rad_s, q_enu) -> np.ndarray:
        """`stage_rows`'s loop through `follow`: no kernel to load for a short batch."""
        out = np.full_like(q_enu, np.nan)
        rate = None
        for i, (q, a_ok, g_ok) in enumerate(zip(q_enu.tolist(), accel[1].tolist(), gyro[1].tolist())):
            if g_ok:
                rate = tuple((gyro[0][i] * _RAD).tolist())
            if q[0] != q[0]:
                self.state[11] = 0.0
                continue
            out[i] = self.follow(float(dt_s[i]), tuple(accel[0][i].tolist()) if a_ok else None, rate,
                                 tuple(offset_rad_s[i].tolist()), tuple(q))
        return out


__all__ = ["STATE_LEN", "TiltStage", "new_state", "stage_output", "stage_rows", "stage_start", "stage_step"]
