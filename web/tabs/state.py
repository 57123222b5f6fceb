"""The view state a control-panel tab may change for its own browser tab (implemented by web.tab_view.TabView)."""

from __future__ import annotations


class TabState:
    """This browser tab's own view: what the panel's callbacks change without asking the pipeline."""

    algorithm_seen: str = ""
    """The algorithm the Fusion tab last showed as chosen (web.tabs.fusion)."""
    frame_seen: str = ""

    def set_ghosts(self, names: list[str]) -> None: ...

    def align(self) -> None: ...

    def unalign(self) -> None: ...

    def set_raw_charts(self, raw: bool) -> None: ...

    def set_sphere_visible(self, visible: bool) -> None: ...

    def load_model(self, filename: str | None, data: bytes | None, client=None) -> None: ...

    def add_board(self, url: str) -> None: ...
