"""Imports go one way only: web → studio → firmware_protocol, library code never reaches up into the CLI, and
no modules import each other round in a cycle (AST scans of every module, function-level imports included)."""

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYERS = {"firmware_protocol": 0, "studio": 1, "web": 2}
STDLIB_ONLY = "firmware_protocol"
COMPOSITION_ROOTS = {"studio/commands/run.py", "studio/commands/replay.py"}
"""The CLI commands that start the web view wire the layers together: they alone may import `web`,
and only inside a function, so importing the studio never imports the page."""


def violations(root: Path) -> list[str]:
    bad = []
    modules = _all_modules(root)
    for package, level in LAYERS.items():
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            top_level = _resolved_imports(root, path, modules, top_level_only=True)
            for lineno, name in _resolved_imports(root, path, modules):
                if rel in COMPOSITION_ROOTS and name.split(".")[0] == "web" and (lineno, name) not in top_level:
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


CLI_MODULES = ("studio.commands", "studio.cli", "argparse")
"""The command line (and its parser, so no argparse Namespace reaches the library): it drives the library
and is never imported by it."""
CLI_FILES = {"studio/cli.py"}
"""Files that are the command line besides studio/commands/ and the packages' __main__.py (they may import it)."""


def _is_cli(rel: str) -> bool:
    return rel in CLI_FILES or rel.startswith("studio/commands/") or rel.endswith("/__main__.py")


def cli_imports(root: Path) -> list[str]:
    """Every import of `studio.commands`, `studio.cli` or argparse from library code (studio/ outside the
    command line, web/, firmware_protocol/), at any depth of the module."""
    bad = []
    modules = _all_modules(root)  # once, not once a file (a scan of every package per module)
    for package in LAYERS:
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            if _is_cli(rel):
                continue
            for lineno, name in _resolved_imports(root, path, modules):
                if any(name == m or name.startswith(m + ".") for m in CLI_MODULES):
                    bad.append(f"{rel}:{lineno} imports {name} (library code must not import the command line)")
    return bad


@functools.lru_cache(maxsize=None)
def _parsed_text(text: str, filename: str) -> ast.Module:
    """The syntax tree of one module's source, parsed once per session: the scans below read it, none changes it,
    and four of them (five parses) walk every module of the three packages."""
    return ast.parse(text, filename=filename)


def _parse(path: Path) -> ast.Module:
    """`path`'s syntax tree, from its text as it is now (a planted or edited file is parsed afresh)."""
    return _parsed_text(path.read_text(encoding="utf-8"), str(path))


def _module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _all_modules(root: Path) -> dict[str, Path]:
    return {_module_name(root, p): p for package in LAYERS for p in sorted((root / package).rglob("*.py"))}


def _resolved_imports(root: Path, path: Path, modules: dict[str, Path] | None = None,
                      top_level_only: bool = False) -> list[tuple[int, str]]:
    """(line, module) of every import in `path` (at its top level only, with `top_level_only`), relative ones
    resolved; `from package import submodule` names the submodule (when `modules` knows it), `from module
    import name` the module."""
    modules = _all_modules(root) if modules is None else modules
    here = _module_name(root, path).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    tree = _parse(path)
    found = []
    for node in ast.iter_child_nodes(tree) if top_level_only else ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                found.append((node.lineno, sub if sub in modules else module))
    return found


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module → the modules of the scanned packages it imports (anywhere in it). An import of a package's
    submodule does not count as one of the package itself (Python runs the package first, but the package
    importing its submodules is not a cycle)."""
    modules = _all_modules(root)
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets = set()
        for _, imported in _resolved_imports(root, path, modules):
            parts = imported.split(".")
            while parts and ".".join(parts) not in modules:  # `import a.b.c` of an attribute path
                parts.pop()
            if parts and ".".join(parts) != name:
                targets.add(".".join(parts))
        graph[name] = targets
    return graph


def import_cycles(root: Path) -> list[list[str]]:
    """The strongly connected components of more than one module in the import graph (Tarjan's algorithm,
    iterative), each as a cycle through its modules, sorted."""
    graph = import_graph(root)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    components.append(_cycle_through(sorted(component), graph))
    return sorted(components)


def _cycle_through(component: list[str], graph: dict[str, set[str]]) -> list[str]:
    """One import cycle through the component's first module: a → b → ... → a (breadth first, so shortest)."""
    members = set(component)
    first = component[0]
    came_from: dict[str, str] = {}
    frontier = [first]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph[node] & members):
                if child == first:
                    path = [node]
                    while path[-1] != first:
                        path.append(came_from[path[-1]])
                    return [first, *reversed(path[:-1]), first] if len(path) > 1 else [first, node, first]
                if child not in came_from:
                    came_from[child] = node
                    following.append(child)
        frontier = following
    return component


def test_library_code_never_imports_the_command_line():
    assert cli_imports(ROOT) == []


def _plant(root: Path, files: dict[str, str]) -> Path:
    """A tree of the three packages with `files` (path → source) in it."""
    for package in LAYERS:
        (root / package).mkdir()
    for rel, source in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(source)
    return root


def test_the_scan_catches_a_library_import_of_the_command_line(tmp_path):
    found = cli_imports(_plant(tmp_path, {
        "studio/commands/__init__.py": "",
        "studio/commands/fuse.py": "from studio.cli import fail\n",  # the command line may import itself
        "studio/cli.py": "import studio.commands\n",
        "studio/analysis/lot.py": "def f():\n    from studio.commands.noise import evaluate_input\n",
        "studio/export.py": "from .cli import fail\n",
        "web/app.py": "import studio.commands.run as run\n",
        "studio/fusion/offline.py": "import argparse\n",
        "firmware_protocol/__main__.py": "import argparse\n",  # a package's own command line
    }))
    assert len(found) == 4, found
    assert any("studio/fusion/offline.py:1 imports argparse" in v for v in found)
    assert any("studio/analysis/lot.py:2 imports studio.commands.noise" in v for v in found)  # function level
    assert any("studio/export.py:1 imports studio.cli" in v for v in found)  # relative
    assert any("web/app.py:1 imports studio.commands.run" in v for v in found)


def test_no_modules_import_each_other_in_a_cycle():
    cycles = import_cycles(ROOT)
    assert cycles == [], "import cycles: " + "; ".join(" → ".join(c) for c in cycles)


def test_the_scan_catches_an_import_cycle(tmp_path):
    _plant(tmp_path, {
        "studio/analysis/__init__.py": "from studio.analysis import lot\n",  # a package importing its module
        "studio/analysis/lot.py": "def f():\n    from . import report\n",  # relative, function level
        "studio/analysis/report.py": "import studio.analysis.lot_report\n",
        "studio/analysis/lot_report.py": "from studio.analysis.lot import Lot\n",
        "studio/a.py": "from studio import b\n",
        "studio/b.py": "import studio.a\n",
        "studio/c.py": "from studio.a import x\nfrom studio.analysis import lot\n",
    })
    assert import_cycles(tmp_path) == [
        ["studio.a", "studio.b", "studio.a"],
        ["studio.analysis.lot", "studio.analysis.report", "studio.analysis.lot_report", "studio.analysis.lot"],
    ]


@pytest.mark.parametrize("package", sorted(LAYERS))
def test_every_module_states_its_job_in_its_first_docstring_line(package):
    missing = []
    for path in sorted((ROOT / package).rglob("*.py")):
        if path.name == "__main__.py":
            continue
        doc = ast.get_docstring(_parse(path))
        if not doc or not doc.strip().splitlines()[0].strip():
            missing.append(str(path.relative_to(ROOT)))
    assert missing == []


MAX_MODULE_LINES = 600
"""A module past this many lines holds more than one job (issue 25): split it by job."""


def test_no_studio_or_web_module_is_over_600_lines():
    long = {p.relative_to(ROOT).as_posix(): n for layer in ("studio", "web") for p in sorted((ROOT / layer).rglob("*.py"))
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert long == {}
