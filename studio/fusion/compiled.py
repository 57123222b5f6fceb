"""The compile switch for the fusion's numba kernels: nopython, cached on disk, no fast-math; plain Python without numba."""

from __future__ import annotations

try:  # numba is a dependency (speed); without it the kernels still run, as plain Python
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only where numba is missing
    _numba = None

HAS_NUMBA = _numba is not None


def jit(fn):
    """`fn` compiled in nopython mode with an on-disk cache (no fast-math: no fused multiply-add and no
    reassociation, so it computes what the Python source computes), or `fn` itself without numba."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, fastmath=False, nogil=True)(fn)
