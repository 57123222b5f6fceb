"""numba's on-disk cache of the fusion's kernels (studio/fusion/compiled.py): an edited helper in another module reaches its cached caller.

Each test builds a tiny `studio` package in a temporary directory with the real compiled.py beside two
tiny kernels (a helper in one module, a cached caller in another) and runs it in fresh Python processes,
as `studio fuse` runs after a `git pull`. Before the digest directory, the second module's cached machine
code kept the old helper: the run after the edit printed the old result.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from studio.fusion.compiled import default_cache_dir, kernel_sources, source_digest

COMPILED_PY = Path(__file__).resolve().parents[1] / "studio" / "fusion" / "compiled.py"
HELPER = "from studio.fusion.compiled import jit\n\n\n@jit\ndef helper(x):\n    return x + {step}\n"
CALLER = ("from studio.fusion.compiled import jit\nfrom studio.fusion.helper_a import helper\n\n\n"
          "@jit\ndef caller(x):\n    return helper(x) * 2.0\n")
RUN = "from studio.fusion.caller_b import caller; print(caller(1.0))"
OFF_LINE = "numba's on-disk cache is off"


def _package(root: Path, step: float = 1.0) -> Path:
    """A tiny `studio` package under `root` (returned: the directory to put on PYTHONPATH)."""
    fusion = root / "pkg" / "studio" / "fusion"
    fusion.mkdir(parents=True)
    (fusion.parent / "__init__.py").write_text("")
    (fusion.parent / "rotations.py").write_text("def dot3(a, b):\n    return a[0] * b[0]\n")
    (fusion / "__init__.py").write_text("")
    shutil.copy(COMPILED_PY, fusion / "compiled.py")
    (fusion / "helper_a.py").write_text(HELPER.format(step=step))
    (fusion / "caller_b.py").write_text(CALLER)
    return root / "pkg"


def _run(pkg: Path, **env_vars: str) -> subprocess.CompletedProcess:
    """`caller(1.0)` in a fresh interpreter that imports only the tiny package; no NUMBA_CACHE_DIR unless given."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(pkg), **env_vars)
    return subprocess.run([sys.executable, "-c", RUN], cwd=pkg, env=env, capture_output=True, text=True,
                          check=True, timeout=300)


def _cache_files(where: Path) -> dict[Path, int]:
    """numba's index and data files under `where`, with their modification times (ns)."""
    return {p: p.stat().st_mtime_ns for p in where.rglob("*.nb[ic]")} if where.exists() else {}


def test_an_edited_helper_reaches_its_cached_caller(tmp_path):
    pkg, xdg = _package(tmp_path), tmp_path / "xdg"
    assert float(_run(pkg, XDG_CACHE_HOME=str(xdg)).stdout) == 4.0
    first = _cache_files(tmp_path)  # wherever numba put it (inside the package before the fix)
    assert len([p for p in first if p.name.startswith("caller_b.caller")]) == 2  # the caller is cached
    assert float(_run(pkg, XDG_CACHE_HOME=str(xdg)).stdout) == 4.0
    assert _cache_files(tmp_path) == first  # the second process loaded the cache, wrote nothing
    (pkg / "studio" / "fusion" / "helper_a.py").write_text(HELPER.format(step=2.0))  # the `git pull`
    assert float(_run(pkg, XDG_CACHE_HOME=str(xdg)).stdout) == 6.0  # (1 + 2) × 2, not the stale (1 + 1) × 2
    assert not _cache_files(pkg)  # nothing written inside the package: a read-only install caches too


def test_the_cache_is_under_the_user_cache_dir_named_by_the_digest(tmp_path):
    pkg, xdg = _package(tmp_path), tmp_path / "xdg"
    _run(pkg, XDG_CACHE_HOME=str(xdg))
    digest = source_digest(pkg / "studio")
    assert {p.relative_to(xdg).parts[:2] for p in _cache_files(xdg)} == {("sensor-fusion-studio", f"numba-{digest}")}


def test_the_digest_changes_with_a_kernel_source_and_only_then(tmp_path):
    studio = tmp_path / "studio"
    (studio / "fusion" / "nxp_v7").mkdir(parents=True)
    files = {"fusion/a.py": "A = 1\n", "fusion/nxp_v7/c.py": "C = 3\n", "rotations.py": "R = 4\n", "other.py": "O = 5\n"}
    for name, text in files.items():
        (studio / name).write_text(text)
    base = source_digest(studio)
    assert kernel_sources(studio) == tuple(sorted(studio / n for n in files if n != "other.py"))
    os.utime(studio / "fusion" / "a.py", ns=(1, 1))  # a new timestamp (a checkout) with the same bytes
    (studio / "other.py").write_text("O = 6\n")  # not a kernel source
    (studio / "fusion" / "__pycache__").mkdir()
    (studio / "fusion" / "__pycache__" / "x.py").write_text("X = 0\n")
    assert source_digest(studio) == base
    seen = {base}
    for name, text in (("fusion/a.py", "A = 2\n"), ("fusion/nxp_v7/c.py", "C = 4\n"), ("rotations.py", "R = 5\n"),
                       ("fusion/new.py", "")):
        (studio / name).write_text(text)
        digest = source_digest(studio)
        assert digest not in seen, name
        seen.add(digest)
    (studio / "fusion" / "new.py").rename(studio / "fusion" / "renamed.py")
    assert source_digest(studio) not in seen


def test_the_user_cache_dir_follows_xdg(tmp_path):
    assert default_cache_dir("ab", {"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "sensor-fusion-studio" / "numba-ab"
    assert default_cache_dir("ab", {}) == Path.home() / ".cache" / "sensor-fusion-studio" / "numba-ab"


def test_a_numba_cache_dir_set_by_the_user_is_respected(tmp_path):
    pkg, xdg, mine = _package(tmp_path), tmp_path / "xdg", tmp_path / "mine"
    assert float(_run(pkg, XDG_CACHE_HOME=str(xdg), NUMBA_CACHE_DIR=str(mine)).stdout) == 4.0
    assert any(p.name.startswith("caller_b.caller") for p in _cache_files(mine))
    assert not xdg.exists() and not _cache_files(pkg)


def test_an_unusable_cache_dir_runs_without_a_cache_and_says_so(tmp_path):
    pkg, not_a_dir = _package(tmp_path), tmp_path / "a-file"
    not_a_dir.write_text("")  # a file where the cache's parent directory should be: fails even as root
    done = _run(pkg, XDG_CACHE_HOME=str(not_a_dir))
    assert float(done.stdout) == 4.0
    assert done.stderr.count(OFF_LINE) == 1, done.stderr
    assert not _cache_files(pkg) and not _cache_files(tmp_path)  # no fall-back to numba's stale-prone __pycache__
