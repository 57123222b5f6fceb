"""NXP V7's per-frame orientation constructions in float32: accelerometer tilt, flat 2-D compass and the 6-DOF eCompass.

Frame codes: 0 = NED, 1 = Android, 2 = Win8 (NXP's THISCOORDSYSTEM). Each function fills a (3, 3) float32
matrix in NXP's convention (see geometry.py) from the sensor-frame vectors the build sees after its HAL.
"""

from __future__ import annotations

import numpy as np

from studio.fusion.nxp_v7.f32 import ONE, ZERO, jit

NED = 0
ANDROID = 1
WIN8 = 2


@jit
def _set_identity(r):
    for i in range(3):
        for j in range(3):
            r[i, j] = ZERO
        r[i, i] = ONE


@jit
def tilt(r, g, frame):
    """NXP's tilt matrix from the accelerometer mean g (NED and Android share one construction)."""
    if frame == WIN8:
        _tilt_win8(r, g)
        return
    gyz = g[1] * g[1] + g[2] * g[2]
    gxyz = gyz + g[0] * g[0]
    if gxyz == ZERO:
        _set_identity(r)
        return
    if gyz == ZERO:  # pointing straight up or down: no roll to speak of
        for i in range(3):
            for j in range(3):
                r[i, j] = ZERO
        r[1, 1] = ONE
        if g[0] >= ZERO:
            r[0, 2] = ONE
            r[2, 0] = -ONE
        else:
            r[0, 2] = -ONE
            r[2, 0] = ONE
        return
    gyz = np.sqrt(gyz)
    gxyz = np.sqrt(gxyz)
    recip = ONE / gxyz
    k = gxyz / gyz
    for i in range(3):
        r[i, 2] = g[i] * recip
    r[0, 0] = gyz * recip
    r[1, 0] = -r[0, 2] * r[1, 2] * k
    r[2, 0] = -r[0, 2] * r[2, 2] * k
    r[0, 1] = ZERO
    r[1, 1] = r[2, 2] * k
    r[2, 1] = -r[1, 2] * k


@jit
def _tilt_win8(r, g):
    gxz = g[0] * g[0] + g[2] * g[2]
    gxyz = gxz + g[1] * g[1]
    if gxyz == ZERO:
        _set_identity(r)
        return
    if gxz == ZERO:
        for i in range(3):
            for j in range(3):
                r[i, j] = ZERO
        r[0, 0] = ONE
        if g[1] >= ZERO:
            r[1, 2] = -ONE
            r[2, 1] = ONE
        else:
            r[1, 2] = ONE
            r[2, 1] = -ONE
        return
    gxz = np.sqrt(gxz)
    gxyz = np.sqrt(gxyz)
    recip = ONE / gxyz
    k = gxyz / gxz
    if g[2] < ZERO:
        k = -k
    for i in range(3):
        r[i, 2] = -g[i] * recip
    r[0, 0] = -r[2, 2] * k
    r[1, 0] = ZERO
    r[2, 0] = r[0, 2] * k
    r[0, 1] = r[0, 2] * r[1, 2] * k
    r[1, 1] = -gxz * recip
    if g[2] < ZERO:
        r[1, 1] = -r[1, 1]
    r[2, 1] = r[1, 2] * r[2, 2] * k


@jit
def compass2d(r, b, frame):
    """NXP's flat 2-D compass matrix from the calibrated field b (a rotation about z only)."""
    bxy = np.sqrt(b[0] * b[0] + b[1] * b[1])
    if bxy == ZERO:
        _set_identity(r)
        return
    r[2, 0] = ZERO
    r[2, 1] = ZERO
    r[0, 2] = ZERO
    r[1, 2] = ZERO
    r[2, 2] = ONE
    # NED: heading from x (north) towards y; Android/Win8: from y (north) towards x, the turn's sign flipped
    cos_h, sin_h = (b[0], b[1]) if frame == NED else (b[1], b[0])
    r[0, 0] = cos_h / bxy
    r[1, 1] = r[0, 0]
    r[1, 0] = sin_h / bxy if frame == NED else -(sin_h / bxy)
    r[0, 1] = -r[1, 0]


@jit
def _cross_into(r, dst, a, b):
    """Column dst of r = column a × column b."""
    r[0, dst] = r[1, a] * r[2, b] - r[2, a] * r[1, b]
    r[1, dst] = r[2, a] * r[0, b] - r[0, a] * r[2, b]
    r[2, dst] = r[0, a] * r[1, b] - r[1, a] * r[0, b]


@jit
def ecompass(r, b, g, frame, alias_moduli):
    """NXP's eCompass matrix from field b and accelerometer g; returns (sin δ, cos δ, |B|, |G|).

    `alias_moduli` reproduces NXP's initialisation calls, which pass one scratch variable for both the
    |B| and the |G| outputs: |G| is overwritten by |B| before sin δ is formed, so
    sin δ = ∓(G·B)/(|B|·|B|) there (README quirk 1; docs/fusion.md).
    """
    sin_d = ZERO
    cos_d = ONE
    sign_g = -ONE if frame == WIN8 else ONE
    for i in range(3):
        r[i, 2] = sign_g * g[i]
        if frame == NED:
            r[i, 0] = b[i]
        else:
            r[i, 1] = b[i]
    if frame == NED:  # y = z × x, then x = y × z
        _cross_into(r, 1, 2, 0)
        _cross_into(r, 0, 1, 2)
    else:  # x = y × z, then y = z × x
        _cross_into(r, 0, 1, 2)
        _cross_into(r, 1, 2, 0)
    m0 = np.sqrt(r[0, 0] * r[0, 0] + r[1, 0] * r[1, 0] + r[2, 0] * r[2, 0])
    m1 = np.sqrt(r[0, 1] * r[0, 1] + r[1, 1] * r[1, 1] + r[2, 1] * r[2, 1])
    m2 = np.sqrt(r[0, 2] * r[0, 2] + r[1, 2] * r[1, 2] + r[2, 2] * r[2, 2])
    if m0 == ZERO or m1 == ZERO or m2 == ZERO:
        _set_identity(r)
        return sin_d, cos_d, ZERO, ZERO
    k0, k1, k2 = ONE / m0, ONE / m1, ONE / m2
    for i in range(3):
        r[i, 0] *= k0
        r[i, 1] *= k1
        r[i, 2] *= k2
    mod_g = m2
    mod_b = np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    if alias_moduli:
        mod_g = mod_b
    dot = g[0] * b[0] + g[1] * b[1] + g[2] * b[2]
    if mod_g != ZERO and mod_b != ZERO:
        if frame == ANDROID:
            sin_d = -dot / (mod_g * mod_b)
        else:
            sin_d = dot / (mod_g * mod_b)
        cos_d = np.sqrt(ONE - sin_d * sin_d)
    return sin_d, cos_d, mod_b, mod_g
