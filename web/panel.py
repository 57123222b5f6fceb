"""The control panel: device and link status, algorithm and frame selection."""

from __future__ import annotations

import viser

from studio import fusion
from studio.pipeline import Command, Pipeline, StudioSnapshot


class Panel:
    """GUI handles and their callbacks; callbacks only post commands to the pipeline."""

    def __init__(self, server: viser.ViserServer, pipeline: Pipeline) -> None:
        gui = server.gui
        self.status = gui.add_markdown("**Status:** starting…")
        with gui.add_folder("Device", expand_by_default=True):
            self.device = gui.add_text("Device", initial_value="", disabled=True)
            self.dialect = gui.add_text("Dialect", initial_value="", disabled=True)
            self.rate = gui.add_number("Rate [Hz]", initial_value=0.0, disabled=True, step=0.1)
            self.samples = gui.add_number("Samples", initial_value=0, disabled=True, step=1)
        with gui.add_folder("Fusion", expand_by_default=True):
            snap = pipeline.snapshot()
            self.algorithm = gui.add_dropdown("Algorithm", options=tuple(fusion.ALGORITHMS), initial_value=snap.algorithm)
            self.frame = gui.add_dropdown("Frame", options=fusion.FRAMES, initial_value=snap.frame)
            self.angles = gui.add_text("Roll/Pitch/Yaw", initial_value="", disabled=True)

        @self.algorithm.on_update
        def _(_event) -> None:
            pipeline.post(Command("select_algorithm", {"name": self.algorithm.value}))

        @self.frame.on_update
        def _(_event) -> None:
            pipeline.post(Command("select_frame", {"frame": self.frame.value}))

    def update(self, snap: StudioSnapshot) -> None:
        self.status.content = f"**Status:** {snap.status}"
        self.device.value = snap.device_url or ""
        self.dialect.value = snap.dialect or ""
        self.rate.value = round(snap.rate_hz, 1)
        self.samples.value = snap.samples_total
        o = snap.orientations.get(snap.algorithm)
        if o is not None:
            self.angles.value = f"{o.roll_deg:7.1f} {o.pitch_deg:7.1f} {o.yaw_deg:7.1f}"
