"""The View tab: this browser tab's own display choices (raw charts, the sphere, the board model)."""

from __future__ import annotations

import viser

from web.tabs.state import TabState


class ViewTab:
    """Raw or calibrated sensor charts, the magnetometer sphere on or off, a board model of the user's own."""

    def __init__(self, gui, view: TabState) -> None:
        self.raw_charts = gui.add_checkbox("Raw sensor charts", initial_value=False)
        self.show_sphere = gui.add_checkbox("Magnetometer sphere", initial_value=True)
        upload = gui.add_upload_button("Load board model (.glb .obj .stl)", icon=viser.Icon.UPLOAD)
        default_model = gui.add_button("Default board model")
        self.raw_charts.on_update(lambda _e: view.set_raw_charts(self.raw_charts.value))
        self.show_sphere.on_update(lambda _e: view.set_sphere_visible(self.show_sphere.value))
        default_model.on_click(lambda _e: view.load_model(None, None))

        @upload.on_upload
        def _(event) -> None:
            f = upload.value
            view.load_model(f.name, f.content, event.client)

    def update(self, _snap) -> None:
        """Nothing of the snapshot: this tab shows only the browser tab's own choices."""
