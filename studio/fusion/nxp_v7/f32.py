"""Single-precision constants and the compile switch shared by the NXP V7 kernels.

NXP's library computes in C `float`; the kernels here keep every intermediate in float32 so that the
rounding that decides NXP's edge cases (the 180° quaternion, exact zeros) falls the same way. Every
literal a kernel uses is one of these typed constants: an untyped Python float in a numba function would
promote the expression to float64.

`jit` compiles with numba when it is installed (cached on disk, no fast-math, so no fused multiply-add
and no reassociation), otherwise it leaves the plain Python function, which gives the same numbers
slowly.
"""

from __future__ import annotations

import numpy as np

from studio.fusion.compiled import HAS_NUMBA, jit  # noqa: F401 (the kernels import them from here)

F = np.float32
ZERO = F(0.0)
ONE = F(1.0)
TWO = F(2.0)
THREE = F(3.0)
HALF = F(0.5)
QUARTER = F(0.25)
PI_OVER_180 = F(0.01745329251994)
ONE_OVER_12 = F(0.083333333)
ONE_OVER_48 = F(0.02083333333)
ONE_OVER_3840 = F(0.0002604166667)
ONE_OVER_SQRT2 = F(0.707106781)
SMALL_Q0 = F(1e-4)
"""Below this scalar part NXP's quaternion-from-matrix takes the vector part from the diagonal."""
CORRUPT_QUAT = F(0.001)
"""A quaternion whose norm is at most this is replaced by the identity when normalised."""
SMALL_ANGLE_SQ_3RD = F(0.02)
SMALL_ANGLE_SQ_5TH = F(0.06)

