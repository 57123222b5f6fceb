"""Small dense linear algebra for the numba Kalman kernel, in place and without allocation.

The kernel (`kalman_compiled`) works on matrices of at most 6 × 6; these loops are what numba compiles
well there, and each mirrors a numpy step of the Python path (`error_state`).
"""

from __future__ import annotations

import math

from studio.fusion.compiled import jit


@jit
def finite_sum(P):
    # `error_state._finite`: a plain sum of the entries, row by row
    t = 0.0
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            t += P[i, j]
    return math.isfinite(t)


@jit
def spd_inverse(S, k, out, L, W):
    """`error_state.spd_inverse` into out[:k, :k]; False when S[:k, :k] is not positive definite.
    L, W: work matrices of at least k × k (Cholesky, for more than 3 rows)."""
    inf = math.inf
    if k == 1:
        a = S[0, 0]
        if not 0.0 < a < inf:
            return False
        out[0, 0] = 1.0 / a
        return True
    if k == 2:
        a, b, d = S[0, 0], S[0, 1], S[1, 1]
        det = a * d - b * b
        if not (0.0 < a < inf and 0.0 < det < inf):
            return False
        r = 1.0 / det
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = d * r, -b * r, -b * r, a * r
        return True
    if k == 3:
        a, b, c, e, f, i = S[0, 0], S[0, 1], S[0, 2], S[1, 1], S[1, 2], S[2, 2]
        ca, cb, cc = e * i - f * f, c * f - b * i, b * f - c * e
        det = a * ca + b * cb + c * cc
        if not (0.0 < a < inf and 0.0 < a * e - b * b < inf and 0.0 < det < inf):
            return False
        r = 1.0 / det
        ce, cf, ci = (a * i - c * c) * r, (b * c - a * f) * r, (a * e - b * b) * r
        ca, cb, cc = ca * r, cb * r, cc * r
        out[0, 0], out[0, 1], out[0, 2] = ca, cb, cc
        out[1, 0], out[1, 1], out[1, 2] = cb, ce, cf
        out[2, 0], out[2, 1], out[2, 2] = cc, cf, ci
        return True
    for j in range(k):
        d = S[j, j]
        for m in range(j):
            d -= L[j, m] * L[j, m]
        if not 0.0 < d < inf:
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, k):
            v = S[i, j]
            for m in range(j):
                v -= L[i, m] * L[j, m]
            L[i, j] = v / d
    for j in range(k):
        W[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, k):
            v = 0.0
            for m in range(j, i):
                v -= L[i, m] * W[m, j]
            W[i, j] = v / L[i, i]
    for i in range(k):
        for j in range(i, k):
            v = 0.0
            for m in range(j, k):
                v += W[m, i] * W[m, j]
            out[i, j] = v
            out[j, i] = v
    return True


@jit
def mm(A, B, out, n, m, k):
    """out[:n, :k] = A[:n, :m] · B[:m, :k] (no allocation: the kernel's products are 6×6 at most)."""
    for i in range(n):
        for j in range(k):
            v = 0.0
            for r in range(m):
                v += A[i, r] * B[r, j]
            out[i, j] = v
