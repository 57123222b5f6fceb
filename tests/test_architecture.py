"""Imports go one way only: web → studio → firmware_protocol (an AST scan of every module)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYERS = {"firmware_protocol": 0, "studio": 1, "web": 2}
STDLIB_ONLY = "firmware_protocol"
COMPOSITION_ROOTS = {"studio/commands/run.py", "studio/commands/replay.py"}
"""The CLI commands that start the web view wire the layers together: they alone may import `web`,
and only inside a function, so importing the studio never imports the page."""


def _imports(path: Path, top_level_only: bool = False) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    nodes = ast.iter_child_nodes(tree) if top_level_only else ast.walk(tree)
    for node in nodes:
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
    return found


def violations(root: Path) -> list[str]:
    bad = []
    for package, level in LAYERS.items():
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            for lineno, name in _imports(path, top_level_only=False):
                if rel in COMPOSITION_ROOTS and name.split(".")[0] == "web" and (lineno, name) not in _imports(path, True):
                    continue
                top = name.split(".")[0]
                if top in LAYERS and LAYERS[top] > level:
                    bad.append(f"{path.relative_to(root)}:{lineno} imports {name} (upward: {package} → {top})")
                if package == STDLIB_ONLY and top in {"numpy", "scipy", "serial", "hid", "viser", "rerun", "filterpy"}:
                    bad.append(f"{path.relative_to(root)}:{lineno} imports {name} (firmware_protocol is stdlib-only)")
    return bad


def test_no_import_goes_against_the_layers():
    assert violations(ROOT) == []


def test_the_scan_catches_an_upward_import(tmp_path):
    for package in LAYERS:
        (tmp_path / package).mkdir()
    (tmp_path / "studio" / "bad.py").write_text("from web.app import StudioApp\n")
    (tmp_path / "firmware_protocol" / "worse.py").write_text("import studio.samples\nimport numpy as np\n")
    (tmp_path / "studio" / "commands").mkdir()
    (tmp_path / "studio" / "commands" / "run.py").write_text("import web.app\ndef f():\n    import web.pose\n")
    found = violations(tmp_path)
    assert len(found) == 4
    assert any("run.py:1 imports web.app" in v for v in found)  # a composition root imports web lazily only
    assert any("studio/bad.py:1 imports web.app" in v for v in found)
    assert any("stdlib-only" in v for v in found)


@pytest.mark.parametrize("package", sorted(LAYERS))
def test_every_module_states_its_job_in_its_first_docstring_line(package):
    missing = []
    for path in sorted((ROOT / package).rglob("*.py")):
        if path.name == "__main__.py":
            continue
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
        if not doc or not doc.strip().splitlines()[0].strip():
            missing.append(str(path.relative_to(ROOT)))
    assert missing == []
