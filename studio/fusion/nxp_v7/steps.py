"""NXP V7's fusion loop for one algorithm: the reset at step 0, then one update per fusion step, over arrays of step means.

Algorithm codes are `ALGORITHM_CODES` (NXP's six). Step 0 is each algorithm's initialisation: NXP sets up
its state from that step's means and returns without filtering (3DOF_G and 6DOF_GY from the tilt,
3DOF_B from the 2-D compass, 6DOF_GB and 9DOF_GBY from the eCompass with the aliased |G|, 3DOF_Y from the
identity). The basic algorithms report their low-pass quaternion, 3DOF_Y its integrated quaternion and
the Kalman filters their a-posteriori quaternion and gyro offset.
"""

from __future__ import annotations

import numpy as np

from studio.fusion.nxp_v7 import kalman
from studio.fusion.nxp_v7.f32 import ONE, ZERO, F, jit
from studio.fusion.nxp_v7.frames_v7 import compass2d, ecompass, tilt
from studio.fusion.nxp_v7.geometry import (lowpass, quat_from_matrix, quat_from_rotvec_deg, quat_mul,
                                           quat_normalise)

Q3, Q3M, Q3G, Q6MA, Q6AG, Q9 = range(6)
ALGORITHM_CODES = {"Q3": Q3, "Q3M": Q3M, "Q3G": Q3G, "Q6MA": Q6MA, "Q6AG": Q6AG, "Q9": Q9}
LOWPASS_TAU_S = {Q3: 1.0, Q3M: 7.0, Q6MA: 7.0}
"""NXP's orientation low-pass time constants (FLPFSECS_*) for the basic algorithms."""


def lowpass_factor(fdeltat: np.float32, tau_s: float) -> np.float32:
    """NXP's flpf: fdeltat/τ, or 1 (all pass) when τ is not longer than a step."""
    tau = F(tau_s)
    return F(fdeltat / tau) if tau > fdeltat else F(1.0)


@jit
def _basic_matrix(code, r, g, b, frame, alias):
    if code == Q3:
        tilt(r, g, frame)
    elif code == Q3M:
        compass2d(r, b, frame)
    else:
        ecompass(r, b, g, frame, alias)


@jit
def fusion_step(code, frame, k, g, b, w_mean, fifo, valid_cal, field, params, flpf, r, work, st, q):
    """NXP's fusion step `k` of algorithm `code` (step 0: its reset) on one step's means and gyro FIFO.

    State: `st` (the Kalman filters' vector, `kalman.STATE_SIZE`) and `q` (4 float32: the reported
    quaternion, which the basic algorithms low-pass); `r` and `work` are scratch. The batch loop and the
    streaming estimator both call this, one step at a time.
    """
    if code == Q3 or code == Q3M or code == Q6MA:
        _basic_matrix(code, r, g, b, frame, k == 0)
        inst = quat_from_matrix(r)
        out = inst if k == 0 else lowpass(inst, (q[0], q[1], q[2], q[3]), flpf)
    elif code == Q3G:
        if k == 0:
            out = (ONE, ZERO, ZERO, ZERO)
        else:
            out = quat_normalise(quat_mul((q[0], q[1], q[2], q[3]),
                                          quat_from_rotvec_deg(w_mean[0], w_mean[1], w_mean[2], params[kalman.P_DT])))
    elif code == Q6AG:
        if k == 0:
            kalman.k6_init(st, g, w_mean, frame, r)
        else:
            kalman.k6_step(st, g, fifo, params, frame, work)
        out = (st[0], st[1], st[2], st[3])
    else:
        if k == 0:
            kalman.k9_init(st, b, g, w_mean, frame, r)
        else:
            kalman.k9_step(st, b, g, fifo, params, frame, valid_cal != 0, field, field * field, work)
        out = (st[0], st[1], st[2], st[3])
    q[0] = out[0]
    q[1] = out[1]
    q[2] = out[2]
    q[3] = out[3]


def new_step_state():
    """(r, work, st, q): the scratch and state arrays `fusion_step` carries from one step to the next."""
    return (np.zeros((3, 3), dtype=np.float32), np.zeros((kalman.WORK_ROWS, kalman.WORK_COLS), dtype=np.float32),
            np.zeros(kalman.STATE_SIZE, dtype=np.float32), np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))


@jit
def run_steps(code, frame, accel_g, mag_ut, gyro_dps, gyro_counts, valid_cal, field_ut, params, flpf,
              quat_out, offset_out, r, work, st, q):
    """Fill quat_out (S, 4) and, for the Kalman filters, offset_out (S, 3) with each step's reported output
    (from a fresh `new_step_state()`: r, work, st, q)."""
    n_steps = accel_g.shape[0]
    for k in range(n_steps):
        fusion_step(code, frame, k, accel_g[k], mag_ut[k], gyro_dps[k], gyro_counts[k], valid_cal[k], field_ut[k],
                    params, flpf, r, work, st, q)
        for i in range(4):
            quat_out[k, i] = q[i]
        if code == Q6AG or code == Q9:
            offset_out[k, 0] = st[kalman.B]
            offset_out[k, 1] = st[kalman.B + 1]
            offset_out[k, 2] = st[kalman.B + 2]
