"""NXP's orientation matrices from one reading, per frame (V7 orientation.c): 3-DOF tilt, 2-D mag compass, eCompass.

Every function returns NXP's R (global → device, rows) from readings already in the frame's device
axes and accelerometer sign (`frames.device_accel`, `frames.device_vec`).
"""

from __future__ import annotations

import math

from studio.rotations import cross3, dot3

_I = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def tilt_matrix(frame: str, g) -> tuple:
    """3-DOF accelerometer tilt (yaw implicitly 0). NED/Android twist at 90° pitch/roll, Win8 at 90° roll."""
    gx, gy, gz = g
    if frame == "Win8":
        mxz2 = gx * gx + gz * gz
        m2 = mxz2 + gy * gy
        if m2 == 0.0:
            return _I
        if mxz2 == 0.0:
            s = -1.0 if gy >= 0.0 else 1.0
            return ((1.0, 0.0, 0.0), (0.0, 0.0, s), (0.0, -s, 0.0))
        mxz = math.sqrt(mxz2)
        m = math.sqrt(m2)
        tmp = m / mxz
        if gz < 0.0:
            tmp = -tmp
        rxz, ryz, rzz = -gx / m, -gy / m, -gz / m
        ryy = -mxz / m
        if gz < 0.0:
            ryy = -ryy
        return (
            (-rzz * tmp, rxz * ryz * tmp, rxz),
            (0.0, ryy, ryz),
            (rxz * tmp, ryz * rzz * tmp, rzz),
        )
    myz2 = gy * gy + gz * gz
    m2 = myz2 + gx * gx
    if m2 == 0.0:
        return _I
    if myz2 == 0.0:
        if gx >= 0.0:
            return ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0))
        return ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0))
    myz = math.sqrt(myz2)
    m = math.sqrt(m2)
    tmp = m / myz
    rxz, ryz, rzz = gx / m, gy / m, gz / m
    return (
        (myz / m, 0.0, rxz),
        (-rxz * ryz * tmp, rzz * tmp, ryz),
        (-rxz * rzz * tmp, -ryz * tmp, rzz),
    )


def mag2d_matrix(frame: str, b) -> tuple:
    """2-D compass assuming the board is flat: a rotation about z from the horizontal field."""
    bx, by = b[0], b[1]
    m = math.hypot(bx, by)
    if m == 0.0:
        return _I
    if frame == "NED":
        c, s = bx / m, by / m
        return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))
    c, s = by / m, bx / m
    return ((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))


def ecompass_matrix(frame: str, g, b) -> tuple[tuple, float, bool]:
    """(R, delta_deg, ok): the 6-DOF eCompass and the geomagnetic inclination δ (positive down).

    NED: z ← G, x ← B, y = z × x, x = y × z. Android: z ← G, y ← B, x = y × z, y = z × x.
    Win8: z ← −G, then as Android. ok is False (and R identity) when G and B are parallel or zero.
    """
    if frame == "NED":
        z = g
        y = cross3(z, b)
        x = cross3(y, z)
    else:
        z = g if frame == "Android" else (-g[0], -g[1], -g[2])
        x = cross3(b, z)
        y = cross3(z, x)
    nx = math.sqrt(dot3(x, x))
    ny = math.sqrt(dot3(y, y))
    nz = math.sqrt(dot3(z, z))
    if nx == 0.0 or ny == 0.0 or nz == 0.0:
        return _I, 0.0, False
    r = tuple((x[i] / nx, y[i] / ny, z[i] / nz) for i in range(3))
    nb = math.sqrt(dot3(b, b))
    gdotb = dot3(g, b)
    sign = -1.0 if frame == "Android" else 1.0  # Android's Gc is acceleration-positive (points up)
    delta = math.degrees(math.asin(max(-1.0, min(1.0, sign * gdotb / (nz * nb))))) if nb > 0 else 0.0
    return r, delta, True
