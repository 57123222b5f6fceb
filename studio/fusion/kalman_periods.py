"""The Kalman filters' batch of fusion periods in sequence: `close_block` for the start and the locks, the compiled kernel between, and the magnetic reasons worded from the record.

`KalmanEstimator.update_batch` builds the periods (`kalman_batch`) and calls `close_periods`; the filter
state is the `KalmanCore` passed in (this module does not import kalman.py, which imports it).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from studio.fusion import kalman_batch
from studio.fusion.estimator import MagStatusColumns
from studio.fusion.kalman_mag import GATE_FIGURES, disturbance_reason
from studio.fusion.kalman_params import KalmanParams
from studio.rotations import Quat

_HELD, _SINCE = GATE_FIGURES.index("held"), GATE_FIGURES.index("since_s")

COMPILED_MIN_PERIODS = 8000
"""Fusion periods (200 s at 40 Hz) from which `update_batch` runs them compiled: loading the cached kernel
costs about as much as `close_block` on this many (docs/fusion.md, "Speed")."""


class Block(NamedTuple):
    """One fusion period's readings, as both the live and the batch paths build them.

    t_s: time of the sample that closes the period (s); tau_s: the period's length (s); accel_g,
    mag_ut: the mean readings over the period in the board's attitude at the period's start (each
    reading turned by the gyro rotation from the start to its sample), None when it had none; gyro_dps:
    the mean gyro reading (board axes), None when it had none; gyro_seen: whether any
    gyro reading has arrived yet (the integration starts with the first one); gyro_delta: the rotation
    the held gyro rates integrate to over the period (board axes, offset not yet subtracted).
    """

    t_s: float
    tau_s: float
    accel_g: tuple[float, float, float] | None
    mag_ut: tuple[float, float, float] | None
    gyro_dps: tuple[float, float, float] | None
    gyro_seen: bool
    gyro_delta: Quat


def close_periods(core, per: kalman_batch.Periods, compiled_choice: bool | None):
    """Runs every closed period of `per` through `core` (a `KalmanCore`): (orientation (k, 4), gyro offset
    (k, 3), the magnetic gate's figures (k, `GATE_FIGURES`)) after each close, NaN rows before the filter
    has started. compiled_choice: True the kernel, False `close_block` only, None by the period count."""
    kc = len(per.close_idx)
    q_close = np.full((kc, 4), np.nan)
    b_close = np.full((kc, 3), np.nan)
    gate_out = np.full((kc, len(GATE_FIGURES)), np.nan)
    relock = set(per.relock_periods.tolist())
    locks = sorted(relock)
    compiled = kc >= COMPILED_MIN_PERIODS if compiled_choice is None else compiled_choice
    if compiled:
        from studio.fusion import kalman_compiled  # numba and its cached kernel load only for long inputs

        compiled = kalman_compiled.HAS_NUMBA
    cols = None if compiled else per.closed_columns()
    gate = core.mag
    done, records = [], []  # the Python closes' records, written into the arrays in one pass at the end
    j = 0
    while j < kc:
        if j in relock:
            core.lock_to_ecompass()
        if compiled and core.initialised and not core.lock_pending:
            j1 = next((k for k in locks if k > j), kc)
            state, P = kalman_compiled.pack(core)
            prm, q_rate = kalman_compiled.params_vector(core.p, core.use_mag)
            t_c, tau_c, acc_c, mag_c, gyr_c, _, d_c = per.closed
            kalman_compiled.run_periods(j, j1, t_c, tau_c, acc_c, mag_c, gyr_c, d_c, core.use_mag, prm, q_rate,
                                        state, P, q_close, b_close, gate_out)
            kalman_compiled.unpack(core, state, P)
            j = j1
            continue
        c = cols if cols is not None else per.closed_columns(j, j + 1)
        i = j if cols is not None else 0
        core.close_block(Block(c[0][i], c[1][i], c[2][i], c[3][i], c[4][i], c[5][i], c[6][i]))
        if core.initialised:
            done.append(j)
            records.append((core.q, core.b, gate.figures(core.turn_rate_dps())))
        j += 1
    if done:
        q_close[done], b_close[done], gate_out[done] = (np.array(c) for c in zip(*records))
    return q_close, b_close, gate_out


def reasons(p: KalmanParams, gate_out: np.ndarray) -> list[str]:
    """Each close's disturbance reason ("" where the heading was corrected), from the gate's figures."""
    out = [""] * len(gate_out)
    for j in np.flatnonzero(gate_out[:, _HELD] == 1.0).tolist():
        _, _, norm, dip, field, ref_dip, cand_s, turn = gate_out[j].tolist()
        out[j] = disturbance_reason(p, norm, dip, field, ref_dip, None if math.isnan(cand_s) else cand_s, turn)
    return out


def status_columns(per: kalman_batch.Periods, gate_out: np.ndarray, p: KalmanParams, rows: np.ndarray,
                   n_all: int) -> MagStatusColumns:
    """The magnetic status of each of n_all rows (NaN / "" outside `rows`, the timed rows `per` covers)."""
    status = MagStatusColumns(np.full(n_all, np.nan), np.full(n_all, np.nan), np.full(n_all, "", dtype=object))
    status.disturbed[rows] = kalman_batch.row_states(per, gate_out[:, _HELD])
    status.since_s[rows] = kalman_batch.row_states(per, gate_out[:, _SINCE])
    status.reason[rows] = kalman_batch.row_states(per, reasons(p, gate_out), "")
    return status


__all__ = ["COMPILED_MIN_PERIODS", "Block", "close_periods", "reasons", "status_columns"]
