"""NXP Sensor Fusion Library V7.20's algorithms as its C code computes them (float32, NXP's data path and quirks).

`run_nxp_v7(code, rate_hz, accel_g, gyro_dps, mag_ut, frame, calibration=None, oversample=None)` runs one
of NXP's algorithms (Q3, Q3M, Q3G, Q6MA, Q6AG, Q9; `nxp_code` maps the V7 names) over row arrays and
returns one output row per input row. Checked step by step against NXP's own outputs in
../shared/data/nxp_v7 (tests/test_nxp_v7_fidelity.py); docs/fusion.md, "NXP V7 as on the board".
"""

from studio.fusion.nxp_v7.batch import V7_NAMES, NxpV7Result, StoredCalibration, nxp_code, run_nxp_v7

__all__ = ["V7_NAMES", "NxpV7Result", "StoredCalibration", "nxp_code", "run_nxp_v7"]
