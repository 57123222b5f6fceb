"""NXP V7's live magnetic calibration: its magnetic buffer and the 4/7/10-element solver schedule, one time slice per fusion step.

Per step, as NXP's processMagData does: the step's magnetometer mean is calibrated with the current
calibration (Bc = invW·(Bs − V); what the algorithms read this step), stored in the 14 × 28-bin buffer
indexed by Bc's direction (unless a solver is reading it), and one slice of the running solver is done.
Without a solver running, one starts when the buffer first holds 110 / 220 / 330 measurements (4-, 7-,
10-element, each tried once, the best first) or every 300 s. A finished trial is accepted when
10 ≤ B ≤ 90 µT, its fit error ≤ 15 % and either better than the current one or from a more complex model
with fit error ≤ 3.5 %; a rejected 10-element trial clears the buffer. The current fit error ages by
1/(rate·86400) per step. The results take effect in the same step, after the field was calibrated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.fusion.nxp_v7.f32 import ONE, ZERO, F, jit
from studio.fusion.nxp_v7.magcal_solvers import (BINS_X, BINS_Y, FS_TRB, FS_TRFIT, JS_SLICE, slice_4,
                                                 slice_eigen)

MIN_MEASUREMENTS = (110, 220, 330)
"""Buffer counts for a first 4-, 7- and 10-element attempt."""
MAX_MEASUREMENTS = 360
CAL_INTERVAL_S = 300
MESH_DELTA_COUNTS = 50
MIN_FIELD_UT = F(10.0)
MAX_FIELD_UT = F(90.0)
FIT_AGEING_S = F(86400.0)
DEFAULT_FIELD_UT = F(50.0)
COUNTS_PER_UT = F(10.0)
EVENT_COLUMNS = 17  # step, model, V (3), invW (9), B, fit error, accepted


@dataclass(frozen=True)
class MagcalEvent:
    """One solver completion: the trial result and whether NXP adopted it."""

    step: int
    model: int
    hard_iron_ut: tuple[float, float, float]
    soft_iron_inv: tuple[tuple[float, float, float], ...]
    field_ut: float
    fit_error_pct: float
    accepted: bool


@dataclass(frozen=True)
class LiveCalibration:
    """Per step: the calibrated field the algorithms read, the calibration model in force, its field; the events."""

    mag_ut: np.ndarray
    valid: np.ndarray
    field_ut: np.ndarray
    events: tuple[MagcalEvent, ...]


@jit
def _cdiv(a, b):
    """C integer division (truncation toward zero)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b >= 0) else -q


@jit
def _int16(x):
    return ((x + 32768) % 65536) - 32768


@jit
def _tangents():
    out = np.zeros(BINS_X - 1, dtype=np.int64)
    for i in range(BINS_X - 1):
        x = F(3.141592654) * (F(-0.5) + F(i + 1) / F(BINS_X))
        out[i] = int(F(100.0) * np.tan(x))
    return out


@jit
def _store(bs, index, j, k, ibs, loop):
    for c in range(3):
        bs[c, j, k] = ibs[c]
    index[j, k] = loop


@jit
def update_buffer(bs, index, tan, count, ibs, ibc, loop):
    """NXP's buffer update with the step's mean counts `ibs` binned by calibrated `ibc`; returns the new count."""
    if ibc[2] == 0:
        return count
    tj = _int16(_cdiv(100 * ibc[0], ibc[2]))  # NXP keeps the ratios in int16: large ones wrap around
    tk = _int16(_cdiv(100 * ibc[1], ibc[2]))
    j = 0
    while j < BINS_X - 1 and tj >= tan[j]:
        j += 1
    k = 0
    while k < BINS_X - 1 and tk >= tan[k]:
        k += 1
    if ibc[0] < 0:
        k += BINS_X
    if count == MAX_MEASUREMENTS:
        occupied = index[j, k] != -1
        _store(bs, index, j, k, ibs, loop)
        if not occupied:  # retire the oldest entry
            oldest = loop
            lj = 0
            lk = 0
            for a in range(BINS_X):
                for b in range(BINS_Y):
                    if index[a, b] < oldest and index[a, b] != -1:
                        lj = a
                        lk = b
                        oldest = index[a, b]
            index[lj, lk] = -1
        return count
    if index[j, k] == -1:
        _store(bs, index, j, k, ibs, loop)
        return count + 1
    delta = abs(ibs[0] - bs[0, j, k]) + abs(ibs[1] - bs[1, j, k]) + abs(ibs[2] - bs[2, j, k])
    if delta < MESH_DELTA_COUNTS:
        _store(bs, index, j, k, ibs, loop)
        return count
    too_close = False
    lj = 0
    lk = 0
    a = 0
    while not too_close and a < BINS_X:
        b = 0
        while not too_close and b < BINS_Y:
            if index[a, b] != -1:
                d = abs(ibs[0] - bs[0, a, b]) + abs(ibs[1] - bs[1, a, b]) + abs(ibs[2] - bs[2, a, b])
                if d < MESH_DELTA_COUNTS:
                    too_close = True
            else:
                lj = a
                lk = b
            b += 1
        a += 1
    if not too_close:
        _store(bs, index, lj, lk, ibs, loop)
        return count + 1
    return count


# istate: integer scalars of the calibration loop; fstate: its float32 scalars
I_VALID, I_COUNT, I_IN_PROGRESS, I_READ_ONLY, I_TRIED = 0, 1, 2, 3, 4  # I_TRIED..+2: 4-, 7-, 10-element tried
F_FIELD, F_FIT = 0, 1


def new_live_state() -> tuple:
    """The arrays NXP's calibration loop carries between steps (power-on: V = 0, invW = I, B = 50 µT, fit
    100 %, an empty buffer), in `live_step`'s order after its first eight arguments."""
    f = np.float32
    fstate = np.array([DEFAULT_FIELD_UT, 100.0], dtype=f)
    istate = np.zeros(8, dtype=np.int64)
    return (np.zeros(3, dtype=f), np.eye(3, dtype=f), fstate, istate,
            np.zeros((3, BINS_X, BINS_Y), dtype=np.int64), np.full((BINS_X, BINS_Y), -1, dtype=np.int64),
            _tangents(), np.zeros((10, 10), dtype=f), np.zeros((10, 10), dtype=f), np.zeros(10, dtype=f),
            np.zeros(4, dtype=f), np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.int64), np.zeros(3, dtype=f),
            np.zeros(3, dtype=np.int64), np.zeros(3, dtype=f), np.eye(3, dtype=f), np.zeros((3, 3), dtype=f),
            np.zeros((3, 3), dtype=f), np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.int64))


@jit
def live_step(k, mag_counts, mag_ut, interval, ageing, bc_out, event, v, w, fstate, istate, bs, index, tan, a, b,
              va, vb, sums, means, fs, js, tr_v, tr_w, fa, finva, ibc, ibs):
    """NXP's calibration at fusion step `k`: calibrate the step's mean (into `bc_out`), buffer it, run one
    solver slice; True when a solver finished (its row in `event`). The model in force after the step is
    istate[I_VALID], its field fstate[F_FIELD]."""
    for i in range(3):
        ibs[i] = mag_counts[i]
    t0, t1, t2 = mag_ut[0] - v[0], mag_ut[1] - v[1], mag_ut[2] - v[2]
    for i in range(3):
        c = w[i, 0] * t0 + w[i, 1] * t1 + w[i, 2] * t2
        bc_out[i] = c
        ibc[i] = int(c * COUNTS_PER_UT)
    count = istate[I_COUNT]
    if istate[I_READ_ONLY] == 0:
        count = update_buffer(bs, index, tan, count, ibs, ibc, k)
    initiate = 0
    if istate[I_IN_PROGRESS] == 0:
        for m in (2, 1, 0):
            if count >= MIN_MEASUREMENTS[m] and istate[I_TRIED + m] == 0:
                istate[I_TRIED + m] = 1
                initiate = (4, 7, 10)[m]
                break
        if initiate == 0 and k % interval == 0:
            for m in (2, 1, 0):
                if count >= MIN_MEASUREMENTS[m]:
                    istate[I_TRIED + m] = 1
                    initiate = (4, 7, 10)[m]
                    break
        istate[I_IN_PROGRESS] = initiate
    if initiate:
        js[JS_SLICE] = 0
        istate[I_READ_ONLY] = 1
    done = False
    released = False
    js[2] = count
    in_progress = istate[I_IN_PROGRESS]
    if in_progress == 4:
        done, released = slice_4(bs, index, a, b, va, vb, sums, means, fs, js, tr_v, tr_w)
    elif in_progress == 7 or in_progress == 10:
        done, released = slice_eigen(bs, index, a, b, va, sums, means, fs, js, tr_v, tr_w, fa, finva, in_progress)
    if released:
        istate[I_READ_ONLY] = 0
    if initiate:
        count = js[1]  # slice 0 re-counts the buffer
    if done:
        model = in_progress
        istate[I_IN_PROGRESS] = 0
        trb = fs[FS_TRB]
        trfit = fs[FS_TRFIT]
        accepted = False
        if trb >= MIN_FIELD_UT and trb <= MAX_FIELD_UT and trfit <= F(15.0):
            if trfit <= fstate[F_FIT] or (model > istate[I_VALID] and trfit <= F(3.5)):
                accepted = True
                istate[I_VALID] = model
                fstate[F_FIT] = trfit
                fstate[F_FIELD] = trb
                for i in range(3):
                    v[i] = tr_v[i]
                    for j in range(3):
                        w[i, j] = tr_w[i, j]
        elif istate[I_TRIED + 2] != 0:
            count = 0
            for i in range(BINS_X):
                for j in range(BINS_Y):
                    index[i, j] = -1
            istate[I_TRIED] = istate[I_TRIED + 1] = istate[I_TRIED + 2] = 0
        event[0] = k
        event[1] = model
        for i in range(3):
            event[2 + i] = tr_v[i]
            for j in range(3):
                event[5 + 3 * i + j] = tr_w[i, j]
        event[14] = trb
        event[15] = trfit
        event[16] = 1.0 if accepted else 0.0
    if istate[I_VALID]:
        fstate[F_FIT] += ageing
    istate[I_COUNT] = count
    return done


def loop_constants(loop_hz: int) -> tuple[int, np.float32]:
    """(steps between scheduled solver runs, the fit error's ageing per step) at `loop_hz` fusion steps/s."""
    loop_hz = int(max(1, loop_hz))
    return CAL_INTERVAL_S * loop_hz, ONE / (F(loop_hz) * FIT_AGEING_S)


@jit
def run_live_kernel(mag_counts, mag_ut, interval, ageing, bc_out, valid_out, field_out, events, v, w, fstate,
                    istate, bs, index, tan, a, b, va, vb, sums, means, fs, js, tr_v, tr_w, fa, finva, ibc, ibs):
    """NXP's calibration loop over steps; fills the per-step outputs and `events` rows, returns the event count."""
    n_events = 0
    event = np.zeros(EVENT_COLUMNS, dtype=np.float64)
    for k in range(mag_counts.shape[0]):
        if live_step(k, mag_counts[k], mag_ut[k], interval, ageing, bc_out[k], event, v, w, fstate, istate, bs,
                     index, tan, a, b, va, vb, sums, means, fs, js, tr_v, tr_w, fa, finva, ibc, ibs):
            if n_events < events.shape[0]:
                for i in range(EVENT_COLUMNS):
                    events[n_events, i] = event[i]
                n_events += 1
        valid_out[k] = istate[I_VALID]
        field_out[k] = fstate[F_FIELD]
    return n_events


def run_live(mag_counts: np.ndarray, mag_ut: np.ndarray, loop_hz: int) -> LiveCalibration:
    """NXP's live calibration over step means (counts and µT, body axes); `loop_hz` = round(fusion rate)."""
    steps = len(mag_counts)
    bc = np.zeros((steps, 3), dtype=np.float32)
    valid = np.zeros(steps, dtype=np.int32)
    field = np.zeros(steps, dtype=np.float32)
    events = np.zeros((steps // 16 + 4, EVENT_COLUMNS), dtype=np.float64)
    n = run_live_kernel(np.ascontiguousarray(mag_counts, dtype=np.int64), np.ascontiguousarray(mag_ut, np.float32),
                        *loop_constants(loop_hz), bc, valid, field, events, *new_live_state())
    return LiveCalibration(mag_ut=bc, valid=valid, field_ut=field, events=tuple(event_of(row) for row in events[:n]))


def event_of(row: np.ndarray) -> MagcalEvent:
    """The `MagcalEvent` of a solver completion's row (`live_step`'s `event`)."""
    return MagcalEvent(step=int(row[0]), model=int(row[1]), hard_iron_ut=tuple(map(float, row[2:5])),
                       soft_iron_inv=tuple(tuple(map(float, row[5 + 3 * i:8 + 3 * i])) for i in range(3)),
                       field_ut=float(row[14]), fit_error_pct=float(row[15]), accepted=bool(row[16]))
