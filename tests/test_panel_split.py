"""The control panel is one module per tab: each owns its controls and its part of the snapshot (web/tabs/)."""

from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TAB_MODULES = ("device", "fusion", "magcal", "accelgyro", "record", "replay", "view")
CONTROLS = {"add_button", "add_dropdown", "add_checkbox", "add_text", "add_slider", "add_number",
            "add_upload_button", "add_progress_bar", "add_folder"}


def _calls(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {n.func.attr for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)}


def test_the_panel_itself_makes_no_controls():
    assert not (_calls(ROOT / "web" / "panel.py") & CONTROLS)


def test_every_tab_module_has_one_tab_class_that_shows_its_part_of_the_snapshot():
    from web.panel import Panel

    made = {}
    for name in TAB_MODULES:
        module = importlib.import_module(f"web.tabs.{name}")
        tabs = [c for _, c in inspect.getmembers(module, inspect.isclass)
                if c.__module__ == module.__name__ and c.__name__.endswith("Tab")]
        assert len(tabs) == 1, (name, tabs)
        assert callable(getattr(tabs[0], "update", None))
        assert _calls(ROOT / "web" / "tabs" / f"{name}.py") & CONTROLS, name  # its controls live here
        made[name] = tabs[0]
    panel_init = inspect.getsource(Panel.__init__)
    for cls in made.values():
        assert f"{cls.__name__}(" in panel_init
    assert len(panel_init.splitlines()) < 40  # it was 154 lines before the split


def test_a_panel_updates_every_tab(monkeypatch):
    """Panel.update hands the snapshot to each tab (a recorded call per tab, with no browser)."""
    from web.panel import Panel

    seen = []
    panel = Panel.__new__(Panel)
    panel.status, panel.readout = type("H", (), {})(), type("H", (), {})()
    panel.tabs = tuple(type(f"T{i}", (), {"update": lambda self, snap, i=i: seen.append((i, snap))})()
                       for i in range(len(TAB_MODULES)))
    monkeypatch.setattr("web.panel.readout_html", lambda snap, size: "")
    panel.update("SNAP", "status")
    assert seen == [(i, "SNAP") for i in range(len(TAB_MODULES))]
    assert panel.status.content == "status"
