"""NXP V7's time-sliced 4-, 7- and 10-element magnetic calibration solvers in float32: one slice per call, as NXP runs one per fusion step.

The solver's working state lives in `MagcalWork` arrays (NXP's MagCalibration scratch: fmatA, fmatB,
fvecA, fvecB, sums and means of the buffer, the trial V / invW / B / fit error). Each `slice_*` call does
what NXP's slice with the current `itimeslice` does and returns True when the trial result is complete.
The slice layout sets when a result appears: 4-element after 17 steps; 7- and 10-element after one
step per buffer bin (14 × 28) plus the Jacobi sweeps, repeated until every off-diagonal element is
exactly zero.
"""

from __future__ import annotations

import numpy as np

from studio.fusion.nxp_v7.f32 import HALF, ONE, TWO, ZERO, F, jit
from studio.fusion.nxp_v7.geometry import invert_in_place

BINS_X = 14
BINS_Y = 28
N_BINS = BINS_X * BINS_Y
ONE_THIRD = F(0.33333333)
UT_PER_COUNT = F(0.1)
FIFTY = F(50.0)

# layout of the float scratch `fs` and int scratch `js`
FS_YTY, FS_TRB, FS_TRFIT = 0, 1, 2
JS_SLICE, JS_M, JS_LIVE = 0, 1, 2
"""js: the slice counter, the count slice 0 found, and the buffer's count now.

NXP reads the buffer's live count where it normalises (fmatA's count entry, the mean added back, the fit
error), and the buffer takes new measurements again before the last slices run: those use the grown
count, not the one the sums were taken over. Kept as NXP does it.
"""


@jit
def _buffer_means(bs, index, sums, means, js):
    """Slice 0 of every solver: buffer count, per-axis sums and means rounded to nearest (C division)."""
    m = 0
    sums[0] = sums[1] = sums[2] = 0
    for i in range(BINS_X):
        for j in range(BINS_Y):
            if index[i, j] != -1:
                m += 1
                for k in range(3):
                    sums[k] += bs[k, i, j]
    half = m >> 1
    for k in range(3):
        if sums[k] >= 0:
            means[k] = (sums[k] + half) // m
        else:
            means[k] = -((-(sums[k] - half)) // m)
    js[JS_M] = m
    return m


@jit
def eig_slice(a, v, d, i, j, n):
    """One Jacobi rotation zeroing a[i, j] (i < j) of the symmetric a; v collects the eigenvectors, d the eigenvalues."""
    cot2phi = HALF * (d[j] - d[i]) / a[i, j]
    tanphi = ONE / (abs(cot2phi) + np.sqrt(ONE + cot2phi * cot2phi))
    if cot2phi < ZERO:
        tanphi = -tanphi
    cosphi = ONE / np.sqrt(ONE + tanphi * tanphi)
    sinphi = tanphi * cosphi
    tanhalf = sinphi / (ONE + cosphi)
    t = tanphi * a[i, j]
    d[i] -= t
    d[j] += t
    a[i, j] = ZERO
    for k in range(n):
        t = v[k, i]
        v[k, i] = t - sinphi * (v[k, j] + tanhalf * t)
        v[k, j] = v[k, j] + sinphi * (t - tanhalf * v[k, j])
    for k in range(i):
        t = a[k, i]
        a[k, i] = t - sinphi * (a[k, j] + tanhalf * t)
        a[k, j] = a[k, j] + sinphi * (t - tanhalf * a[k, j])
    for k in range(i + 1, j):
        t = a[i, k]
        a[i, k] = t - sinphi * (a[k, j] + tanhalf * t)
        a[k, j] = a[k, j] + sinphi * (t - tanhalf * a[k, j])
    for k in range(j + 1, n):
        t = a[i, k]
        a[i, k] = t - sinphi * (a[j, k] + tanhalf * t)
        a[j, k] = a[j, k] + sinphi * (t - tanhalf * a[j, k])


@jit
def _pair(k, n):
    """The k-th above-diagonal element (row-major) of an n × n matrix."""
    i = 0
    row = n - 1
    while k >= row:
        k -= row
        i += 1
        row -= 1
    return i, i + 1 + k


@jit
def _residue(a, n):
    r = ZERO
    for i in range(n):
        for j in range(i + 1, n):
            r += abs(a[i, j])
    return r


@jit
def _start_eigen(a, v, d, n, count):
    a[n - 1, n - 1] = F(count)
    for i in range(1, n):
        for j in range(i):
            a[i, j] = a[j, i]
    for i in range(n):
        for j in range(n):
            v[i, j] = ZERO
        v[i, i] = ONE
        d[i] = a[i, i]


@jit
def slice_4(bs, index, a, b, va, vb, sums, means, fs, js, tr_v, tr_w):
    """One slice of the 4-element (hard iron and field only) least-squares solver; True when done.

    Returns (done, read_only_released): the buffer may be written again once its sums are taken.
    """
    s = js[JS_SLICE]
    released = False
    if s == 0:
        fs[FS_YTY] = ZERO
        for i in range(4):
            va[i] = ZERO
            for j in range(i, 4):
                a[i, j] = ZERO
        _buffer_means(bs, index, sums, means, js)
    elif s <= BINS_X:
        i = s - 1
        for j in range(BINS_Y):
            if index[i, j] != -1:
                z0 = bs[0, i, j] - means[0]
                z1 = bs[1, i, j] - means[1]
                z2 = bs[2, i, j] - means[2]
                a[0, 0] += F(z0 * z0)
                a[0, 1] += F(z0 * z1)
                a[0, 2] += F(z0 * z2)
                a[1, 1] += F(z1 * z1)
                a[1, 2] += F(z1 * z2)
                a[2, 2] += F(z2 * z2)
                sq = F(z0 * z0 + z1 * z1 + z2 * z2)
                va[0] += F(z0) * sq
                va[1] += F(z1) * sq
                va[2] += F(z2) * sq
                va[3] += sq
                fs[FS_YTY] += sq * sq
    elif s == BINS_X + 1:
        a[3, 3] = F(js[JS_LIVE])
        released = True
        for i in range(4):
            for j in range(i + 1):
                val = a[j, i]
                a[i, j] = val
                b[j, i] = val
                b[i, j] = val
        idx = np.zeros((3, 4), dtype=np.int64)
        invert_in_place(b, 4, idx[0], idx[1], idx[2])
    else:
        for i in range(3):
            for j in range(3):
                tr_w[i, j] = ONE if i == j else ZERO
        for i in range(4):
            vb[i] = b[i, 0] * va[0]
            for j in range(1, 4):
                vb[i] += b[i, j] * va[j]
        t = HALF * UT_PER_COUNT
        for i in range(3):
            tr_v[i] = t * vb[i]
        trb = vb[3] * UT_PER_COUNT * UT_PER_COUNT
        for i in range(3):
            trb += tr_v[i] * tr_v[i]
        trb = np.sqrt(abs(trb))
        t = UT_PER_COUNT / F(js[JS_LIVE])
        for i in range(3):
            tr_v[i] += F(sums[i]) * t
        e = vb[0] * va[0]
        for i in range(1, 4):
            e += vb[i] * va[i]
        e = fs[FS_YTY] - TWO * e
        for i in range(4):
            va[i] = a[i, 0] * vb[0]
            for j in range(1, 4):
                va[i] += a[i, j] * vb[j]
        for i in range(4):
            e += vb[i] * va[i]
        e = np.sqrt(abs(e) / F(js[JS_LIVE])) * UT_PER_COUNT * UT_PER_COUNT
        fs[FS_TRB] = trb
        fs[FS_TRFIT] = FIFTY * e / (trb * trb)
        js[JS_SLICE] = s + 1
        return True, released
    js[JS_SLICE] = s + 1
    return False, released


@jit
def _accumulate(bs, index, a, va, means, s, n):
    """Add bin s−1's zero-mean measurement to the 7- or 10-element measurement matrix (upper triangle)."""
    i = (s - 1) // BINS_Y
    j = (s - 1) % BINS_Y
    if index[i, j] == -1:
        return
    if n == 7:
        for k in range(3):
            va[k + 3] = F(bs[k, i, j] - means[k])
            va[k] = va[k + 3] * va[k + 3]
        for k in range(3):
            a[k, 6] += va[k]
    else:
        for k in range(3):
            va[k + 6] = F(bs[k, i, j] - means[k])
        va[0] = va[6] * va[6]
        va[1] = TWO * va[6] * va[7]
        va[2] = TWO * va[6] * va[8]
        va[3] = va[7] * va[7]
        va[4] = TWO * va[7] * va[8]
        va[5] = va[8] * va[8]
        for k in range(6):
            a[k, 9] += va[k]
    for k in range(n - 1):
        for m in range(k, n - 1):
            a[k, m] += va[k] * va[m]


@jit
def slice_eigen(bs, index, a, b, va, sums, means, fs, js, tr_v, tr_w, fa, finva, n):
    """One slice of the 7- (n = 7) or 10-element (n = 10) eigen-decomposition solver; (done, released)."""
    s = js[JS_SLICE]
    released = False
    sweep0 = N_BINS + 2
    n_pairs = n * (n - 1) // 2
    check = sweep0 + n_pairs
    if s == 0:
        for i in range(n):
            for j in range(i, n):
                a[i, j] = ZERO
        _buffer_means(bs, index, sums, means, js)
    elif s <= N_BINS:
        _accumulate(bs, index, a, va, means, s, n)
    elif s == N_BINS + 1:
        released = True
        _start_eigen(a, b, va, n, js[JS_LIVE])
    elif s < check:
        i, j = _pair(s - sweep0, n)
        if abs(a[i, j]) > ZERO:
            eig_slice(a, b, va, i, j, n)
    elif s == check:
        if _residue(a, n) > ZERO:
            js[JS_SLICE] = sweep0
            return False, released
    elif s == check + 1:
        imin = 0
        for i in range(1, n):
            if va[i] < va[imin]:
                imin = i
        if n == 7:
            _finish_7(b, va, imin, fs, js, means, tr_v, tr_w, fa)
            js[JS_SLICE] = s + 1
            return True, released
        _finish_10_coefficients(a, b, va, imin, fs, js, means, tr_v, fa, finva)
    elif s <= check + 4:
        i, j = _pair(s - check - 2, 3)
        if abs(a[i, j]) > ZERO:
            eig_slice(a, b, va, i, j, 3)
    elif s == check + 5:
        if abs(a[0, 1]) + abs(a[0, 2]) + abs(a[1, 2]) > ZERO:
            js[JS_SLICE] = check + 2
            return False, released
    else:
        for j in range(3):
            t = np.sqrt(np.sqrt(abs(va[j])))
            for i in range(3):
                b[i, j] *= t
        for i in range(3):
            for j in range(i, 3):
                w = b[i, 0] * b[j, 0] + b[i, 1] * b[j, 1] + b[i, 2] * b[j, 2]
                tr_w[i, j] = w
                tr_w[j, i] = w
        js[JS_SLICE] = s + 1
        return True, released
    js[JS_SLICE] = s + 1
    return False, released


@jit
def _finish_7(b, va, imin, fs, js, means, tr_v, tr_w, fa):
    det = b[0, imin] * b[1, imin] * b[2, imin]
    if det < ZERO:
        det = abs(det)
        for i in range(7):
            b[i, imin] = -b[i, imin]
    for i in range(3):
        tr_v[i] = -HALF * b[i + 3, imin] / b[i, imin]
    t = -b[6, imin]
    for i in range(3):
        t += b[i, imin] * tr_v[i] * tr_v[i]
    fs[FS_TRFIT] = FIFTY * np.sqrt(abs(va[imin]) / F(js[JS_LIVE])) / abs(t)
    trb = np.sqrt(abs(t)) * UT_PER_COUNT
    t = F(np.float32(abs(det)) ** (-ONE_THIRD))
    for i in range(3):
        for j in range(3):
            fa[i, j] = ZERO
            tr_w[i, j] = ZERO
        fa[i, i] = b[i, imin] * t
        tr_w[i, i] = np.sqrt(abs(fa[i, i]))
    fs[FS_TRB] = F(np.float64(trb) * np.sqrt(abs(np.float64(t))))
    for i in range(3):
        tr_v[i] = (tr_v[i] + F(means[i])) * UT_PER_COUNT


@jit
def _det3(m):
    return (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
            + m[0, 1] * (m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2])
            + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))


@jit
def _inverse_sym3(out, m):
    c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[1, 2]
    c01 = m[1, 2] * m[0, 2] - m[0, 1] * m[2, 2]
    c02 = m[0, 1] * m[1, 2] - m[1, 1] * m[0, 2]
    det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
    if det == ZERO:
        for i in range(3):
            for j in range(3):
                out[i, j] = ONE if i == j else ZERO
        return
    r = ONE / det
    out[0, 0] = c00 * r
    out[0, 1] = out[1, 0] = c01 * r
    out[0, 2] = out[2, 0] = c02 * r
    out[1, 1] = (m[0, 0] * m[2, 2] - m[0, 2] * m[0, 2]) * r
    out[1, 2] = out[2, 1] = (m[0, 2] * m[0, 1] - m[0, 0] * m[1, 2]) * r
    out[2, 2] = (m[0, 0] * m[1, 1] - m[0, 1] * m[0, 1]) * r


@jit
def _finish_10_coefficients(a, b, va, imin, fs, js, means, tr_v, fa, finva):
    fa[0, 0] = b[0, imin]
    fa[0, 1] = fa[1, 0] = b[1, imin]
    fa[0, 2] = fa[2, 0] = b[2, imin]
    fa[1, 1] = b[3, imin]
    fa[1, 2] = fa[2, 1] = b[4, imin]
    fa[2, 2] = b[5, imin]
    det = _det3(fa)
    if det < ZERO:
        for i in range(3):
            for j in range(3):
                fa[i, j] = -fa[i, j]
        det = abs(det)
        for i in range(10):
            b[i, imin] = -b[i, imin]
    _inverse_sym3(finva, fa)
    for i in range(3):
        tr_v[i] = finva[i, 0] * b[6, imin] + finva[i, 1] * b[7, imin] + finva[i, 2] * b[8, imin]
        tr_v[i] *= -HALF
    t = fa[0, 1] * tr_v[0] * tr_v[1] + fa[0, 2] * tr_v[0] * tr_v[2] + fa[1, 2] * tr_v[1] * tr_v[2]
    t *= TWO
    t -= b[9, imin]
    t += fa[0, 0] * tr_v[0] * tr_v[0]
    t += fa[1, 1] * tr_v[1] * tr_v[1]
    t += fa[2, 2] * tr_v[2] * tr_v[2]
    trb = np.sqrt(abs(t))
    fs[FS_TRFIT] = FIFTY * np.sqrt(abs(va[imin] / F(js[JS_LIVE]))) / (trb * trb)
    trb *= UT_PER_COUNT
    for i in range(3):
        tr_v[i] = (tr_v[i] + F(means[i])) * UT_PER_COUNT
    t = F(np.float32(abs(det)) ** (-ONE_THIRD))
    for i in range(3):
        for j in range(3):
            fa[i, j] *= t
    fs[FS_TRB] = F(np.float64(trb) * np.sqrt(abs(np.float64(t))))
    for i in range(3):
        for j in range(3):
            a[i, j] = fa[i, j]
            b[i, j] = ZERO
        b[i, i] = ONE
        va[i] = a[i, i]
