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
from studio.fusion.nxp_v7.geometry import (IDENTITY_Q, lowpass, quat_from_matrix, quat_from_rotvec_deg, quat_mul,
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
def run_steps(code, frame, accel_g, mag_ut, gyro_dps, gyro_counts, valid_cal, field_ut, params, flpf,
              quat_out, offset_out):
    """Fill quat_out (S, 4) and, for the Kalman filters, offset_out (S, 3) with each step's reported output."""
    n_steps = accel_g.shape[0]
    r = np.zeros((3, 3), dtype=np.float32)
    work = np.zeros((kalman.WORK_ROWS, kalman.WORK_COLS), dtype=np.float32)
    st = np.zeros(kalman.STATE_SIZE, dtype=np.float32)
    q = IDENTITY_Q
    dt = params[kalman.P_DT]
    for k in range(n_steps):
        g = accel_g[k]
        b = mag_ut[k]
        if code == Q3 or code == Q3M or code == Q6MA:
            _basic_matrix(code, r, g, b, frame, k == 0)
            inst = quat_from_matrix(r)
            q = inst if k == 0 else lowpass(inst, q, flpf)
        elif code == Q3G:
            if k == 0:
                q = (ONE, ZERO, ZERO, ZERO)
            else:
                w = gyro_dps[k]
                q = quat_normalise(quat_mul(q, quat_from_rotvec_deg(w[0], w[1], w[2], dt)))
        elif code == Q6AG:
            if k == 0:
                kalman.k6_init(st, g, gyro_dps[k], frame, r)
            else:
                kalman.k6_step(st, g, gyro_counts[k], params, frame, work)
            q = (st[0], st[1], st[2], st[3])
        else:
            if k == 0:
                kalman.k9_init(st, b, g, gyro_dps[k], frame, r)
            else:
                field = field_ut[k]
                kalman.k9_step(st, b, g, gyro_counts[k], params, frame, valid_cal[k] != 0, field, field * field,
                               work)
            q = (st[0], st[1], st[2], st[3])
        quat_out[k, 0] = q[0]
        quat_out[k, 1] = q[1]
        quat_out[k, 2] = q[2]
        quat_out[k, 3] = q[3]
        if code == Q6AG or code == Q9:
            offset_out[k, 0] = st[kalman.B]
            offset_out[k, 1] = st[kalman.B + 1]
            offset_out[k, 2] = st[kalman.B + 2]
