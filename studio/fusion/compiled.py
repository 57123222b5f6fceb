"""The compile switch for the fusion's numba kernels: nopython, no fast-math, cached on disk under a digest of their sources; plain Python without numba.

Why the digest: numba keys a cached kernel on its own source file only. A kernel that calls a jitted
helper from another module (`kalman_compiled` calls `studio.rotations`, `lowpass`, `kernel_linalg`, ...;
the NXP V7 modules call each other) has the helper's machine code inside its own, so after an edit or a
`git pull` that changes only the helper, numba loaded the old kernel and the studio silently ran the old
helper. Here every kernel is cached in one directory named after a digest of all the files the kernels
are built from (`kernel_sources`): any change to any of them gives a fresh directory, so a cached kernel
is only ever loaded beside the exact sources it was compiled from.

Where: $XDG_CACHE_HOME (or ~/.cache)/sensor-fusion-studio/numba-<digest>/, never inside the package, so a
read-only install caches too. A NUMBA_CACHE_DIR the user set (environment or numba's config file) is
used as it is, numba's own rule (then staleness across modules is the user's to clear). If the directory
cannot be created or written, the kernels compile in every process without a cache (one log warning).
Old digests' directories are not pruned (a few MB each; `rm -r ~/.cache/sensor-fusion-studio` is safe).
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from pathlib import Path

try:  # numba is a dependency (speed); without it the kernels still run, as plain Python
    import numba as _numba
    from numba.core import config as _numba_config
except ImportError:  # pragma: no cover - exercised only where numba is missing
    _numba = None
    _numba_config = None

HAS_NUMBA = _numba is not None

DIGEST_HEX_CHARS = 16
"""Length of the source digest in the cache directory's name (64 bits of SHA-256: no accidental clash)."""

_STUDIO_DIR = Path(__file__).resolve().parents[1]
_log = logging.getLogger(__name__)


def kernel_sources(studio_dir: Path) -> tuple[Path, ...]:
    """The files the kernels are built from, sorted: every .py under `studio_dir`/fusion (nxp_v7 included)
    and `studio_dir`/rotations.py (the quaternion helpers `kalman_compiled` compiles)."""
    files = [p for p in (studio_dir / "fusion").rglob("*.py") if "__pycache__" not in p.parts]
    rotations = studio_dir / "rotations.py"
    if rotations.is_file():
        files.append(rotations)
    return tuple(sorted(files))


def source_digest(studio_dir: Path) -> str:
    """Hex digest of `kernel_sources`' paths (relative to `studio_dir`) and contents: it changes when any of
    them is edited, added, removed or renamed, and only then (timestamps do not enter it)."""
    h = hashlib.sha256()
    for path in kernel_sources(studio_dir):
        h.update(path.relative_to(studio_dir).as_posix().encode() + b"\0")
        data = path.read_bytes()
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:DIGEST_HEX_CHARS]


def default_cache_dir(digest: str, environ=os.environ) -> Path:
    """$XDG_CACHE_HOME (or ~/.cache)/sensor-fusion-studio/numba-`digest`."""
    base = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sensor-fusion-studio" / f"numba-{digest}"


def _writable_dir(path: Path) -> str | None:
    """None when `path` is (now) a writable directory, else why not."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()  # numba's own test of a cache directory
    except OSError as exc:
        return f"{type(exc).__name__}: {exc}"
    return None


def _resolve_cache_dir() -> str | None:
    """The directory numba caches the kernels in, or None for no cache; sets numba's CACHE_DIR if it was unset."""
    # numba reads NUMBA_* at its import and again before each compilation if they changed; re-read now so
    # that a NUMBA_CACHE_DIR set after numba's import (benchmarks do) is seen before any kernel is decorated.
    _numba_config.reload_config()
    if _numba_config.CACHE_DIR:
        return _numba_config.CACHE_DIR
    try:
        target = default_cache_dir(source_digest(_STUDIO_DIR))
        problem = _writable_dir(target)
    except (OSError, RuntimeError) as exc:  # unreadable sources, or no home directory to cache under
        target, problem = None, f"{type(exc).__name__}: {exc}"
    if problem is not None:
        _log.warning("numba's on-disk cache is off (%s cannot be used: %s): the fusion's kernels compile in "
                     "every process (kalman9 ≈ 15 s of CPU, NXP V7 longer)", target, problem)
        return None
    # The one write to numba's configuration, here at import and before any kernel is decorated: numba's
    # cache locator reads CACHE_DIR when `njit(cache=True)` wraps a function, and numba offers no per-function
    # cache directory. It redirects other packages' cached numba functions in this process too, harmlessly:
    # they are still keyed on their own sources, under their own sub-directory.
    _numba_config.CACHE_DIR = str(target)
    return str(target)


CACHE_DIR = _resolve_cache_dir() if HAS_NUMBA else None
"""Where the kernels' machine code is cached (the user's NUMBA_CACHE_DIR, or the digest directory), or None:
numba missing, or no writable directory (then they compile in every process)."""


def jit(fn):
    """`fn` compiled in nopython mode with the on-disk cache (no fast-math: no fused multiply-add and no
    reassociation, so it computes what the Python source computes), or `fn` itself without numba."""
    if _numba is None:
        return fn
    # If numba re-read a changed environment since our import (it does before a compilation), CACHE_DIR may
    # no longer be ours and numba would fall back to the stale-prone __pycache__: compile without a cache.
    cache = CACHE_DIR is not None and _numba_config.CACHE_DIR == CACHE_DIR
    return _numba.njit(cache=cache, fastmath=False, nogil=True)(fn)
