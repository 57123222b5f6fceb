"""pyproject.toml says what the code imports: every third-party import of the studio is a declared dependency,
every runtime dependency is imported, test oracles sit in the [test] extra, and every pytest marker is used."""

import ast
import functools
import importlib.metadata
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("studio", "web", "firmware_protocol")
OPTIONAL = {"distributed": "dask"}
"""Imports that belong to an extra (the import is inside a function and says how to install it)."""


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _name(requirement: str) -> str:
    """The normalised distribution name of a requirement string ("rerun-sdk==0.41.*" → "rerun-sdk")."""
    return re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9_.\-]+", requirement).group(0)).lower()


def _provided(requirements: list[str]) -> set[str]:
    """The distributions the requirements install by name: each one, and the extras it names that are
    distributions of their own ("dask[distributed]" → dask, distributed)."""
    out = set()
    for r in requirements:
        out.add(_name(r))
        extras = re.search(r"\[([^\]]*)\]", r)
        out |= {_name(e.strip()) for e in extras.group(1).split(",")} if extras else set()
    return out


def third_party_imports(root: Path, packages=PACKAGES) -> dict[str, str]:
    """Top-level import name → the first file importing it, for every non-stdlib, non-project import."""
    found: dict[str, str] = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in PACKAGES:
                        found.setdefault(top, path.relative_to(root).as_posix())
    return found


@functools.cache
def _distributions() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()


def _distribution(import_name: str) -> str:
    dists = _distributions().get(import_name, [import_name])
    return _name(dists[0])


def test_every_third_party_import_is_declared_where_it_belongs():
    project = _project()
    runtime = _provided(project["project"]["dependencies"])
    extras = {k: _provided(v) for k, v in project["project"]["optional-dependencies"].items()}
    missing = []
    for name, where in sorted(third_party_imports(ROOT).items()):
        dist = _distribution(name)
        declared = extras[OPTIONAL[name]] if name in OPTIONAL else runtime
        if dist not in declared:
            missing.append(f"{where} imports {name} ({dist}), not declared in "
                           f"{'[' + OPTIONAL[name] + ']' if name in OPTIONAL else 'dependencies'}")
    assert missing == []


def test_every_runtime_dependency_is_imported_by_the_studio():
    imported = {_distribution(n) for n in third_party_imports(ROOT)}
    unused = [r for r in _project()["project"]["dependencies"] if _name(r) not in imported]
    assert unused == []


def test_filterpy_is_a_test_oracle_only():
    project = _project()["project"]
    assert "filterpy" not in third_party_imports(ROOT)
    assert "filterpy" in third_party_imports(ROOT, ("tests",))
    assert "filterpy" in {_name(r) for r in project["optional-dependencies"]["test"]}
    assert "filterpy" not in {_name(r) for r in project["dependencies"]}


def test_the_import_scan_sees_function_level_and_from_imports(tmp_path):
    (tmp_path / "studio").mkdir()
    (tmp_path / "studio" / "a.py").write_text("import os\nfrom studio import b\ndef f():\n    from scipy.stats import chi2\n")
    (tmp_path / "web").mkdir()
    (tmp_path / "web" / "b.py").write_text("import numpy.linalg as la\nfrom . import c\n")
    assert third_party_imports(tmp_path, ("studio", "web")) == {"scipy": "studio/a.py", "numpy": "web/b.py"}


def test_every_registered_marker_is_used():
    markers = [m.split(":")[0].strip() for m in _project()["tool"]["pytest"]["ini_options"]["markers"]]
    text = "\n".join(p.read_text(encoding="utf-8") for p in sorted((ROOT / "tests").glob("*.py"))
                     if p.name != Path(__file__).name)
    unused = [m for m in markers if f"mark.{m}" not in text]
    assert unused == []
