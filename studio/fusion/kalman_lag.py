"""The tilt rows' lag model: how a gyro-offset error reaches the low-passed accelerometer, as the offset block of the tilt rows' H.

The tilt rows read the accelerometer low-passed in the global frame (`KalmanCore._low_pass`, VQF's idea:
a walker's periodic accelerations average out there, gravity does not). That vector is a weighted mean of
past readings, each turned into the global frame by the attitude estimate of its time and moved with
every correction since (the feedback rotates the filter's states), so its tilt error is not today's
δθ but the weighted mean of the past ones. With the error state's own dynamics, δθ(t) = δθ(tₖ) −
Σ R·T·δb over the periods since tₖ, the low-passed tilt measures

    z = δθ(t) + (A(t) − LP[A](t))·δb,   A(t) = Σ R·T (the attitude integrated over the periods),

LP being the same Butterworth low-pass with the same weights; for a board that does not turn it is
δθ + τ·R·δb, τ the low-pass's group delay (its time constant). Without that block, H = [I₂ 0] says the
measurement is current, and an offset error that the low-pass shows late is taken for a tilt error
and for the wrong offset (kalman9 on tyrex's swinging walks: tilt 4.3° against VQF's 2.7°;
docs/fusion.md).

LP[A] − A is kept directly, as the low-pass's two state matrices relative to the current A: a new
period moves every past input by −R·T, a constant shift of the history, which shifts the states of a
unit-gain direct form II transposed filter by exactly its steady state, then the new input is 0.
Plain loops over the state arrays, so that numba compiles the same functions for the kernel
(`kalman_compiled`); the Python path passes lists.
"""

from __future__ import annotations

LAG_STATES = 18
"""The low-pass's states z1, z2 (3×3 each, row-major: global axis × board axis), in this order."""


def time_constants(params, use_mag: bool) -> tuple[float, float]:
    """(the filter's lag model τ, 0 when off; the τ of its global-frame low-pass) from `KalmanParams`."""
    lag_s = params.kalman9_lag_lpf_s if use_mag else params.kalman6_lag_lpf_s
    return lag_s, lag_s if lag_s > 0.0 else params.accel_lpf_s


def lag_step(z, m, T: float, b0: float, a1: float, a2: float, first: bool, h) -> None:
    """One low-pass period of A − LP[A]: z (LAG_STATES) and h (9, the block H's offset columns: the lag
    matrix A − LP[A], global axis × board axis) in place; m the attitude (board → global rows) at the
    period's close, T its length, (b0, a1, a2) the low-pass's coefficients (b1 = 2·b0, b2 = b0).

    first: the low-pass starts in the steady state of its first input, a history without lag: all 0.
    """
    if first:
        for i in range(LAG_STATES):
            z[i] = 0.0
        for i in range(9):
            h[i] = 0.0
        return
    c1 = 1.0 - b0
    c2 = b0 - a2
    for r in range(3):
        for c in range(3):
            i = 3 * r + c
            x = -m[r][c] * T
            y = z[i] + x * c1  # the output, since the new input (the current A, relative to itself) is 0
            z[i] = z[9 + i] + x * c2 - a1 * y
            z[9 + i] = -a2 * y
            h[i] = -y


def lag_rotate(z, r) -> None:
    """The states after a correction r of the attitude (3×3 rows, global frame): Z ← r·Z for z1 and z2,
    as the low-passed vector itself is moved with the correction."""
    for base in (0, 9):
        for c in range(3):
            v0, v1, v2 = z[base + c], z[base + 3 + c], z[base + 6 + c]
            for k in range(3):
                z[base + 3 * k + c] = r[k][0] * v0 + r[k][1] * v1 + r[k][2] * v2


__all__ = ["LAG_STATES", "lag_rotate", "lag_step", "time_constants"]
