"""The Fusion tab: choose the algorithm and frame, read its angles, compare it with other algorithms."""

from __future__ import annotations

import math

import viser

from studio import fusion
from studio.pipeline import BOARD_FUSION, Command, Pipeline, StudioSnapshot
from web.compare import comparison_html, frame_axes_text, frame_notes_html
from web.markup import esc
from web.tabs.state import TabState

NXP_GROUP = "NXP V7 (as on the board)"
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("the studio's", tuple(a for a in fusion.ALGORITHMS if a not in fusion.REFERENCE_ALGORITHMS)),
    ("references", fusion.REFERENCE_ALGORITHMS),
    (NXP_GROUP, tuple(fusion.NXP_ALGORITHMS)),
    ("the board's own", (BOARD_FUSION,)),
)
"""The algorithm choice's groups, in the panel's order: the studio's filters, the reference libraries, NXP
V7.20's own code as the library on a board computes it, the board's on-board fusion."""
CHOICES = tuple(name for _, names in GROUPS for name in names)
COMPARABLE = tuple(name for name in CHOICES if name != "altitude")
"""What can be drawn as a ghost board: every orientation estimator (altitude gives none)."""
COMPARE_HINT = "{name} as a ghost board, in the table, and dashed on the angles chart (in its colour)"
ALGORITHM_HINT = ("The studio's filters go by their own names; '· reference' marks the reference libraries' code "
                  f"(VQF, x-io Fusion); '· {NXP_GROUP}' NXP V7.20's algorithms as NXP's library computes them on "
                  f"a board (compare one with '{BOARD_FUSION}', the board's own on-board fusion, to see whether "
                  "its firmware matches NXP's library)")


def choice_label(name: str) -> str:
    """The algorithm choice's text for `name`: the studio's filters and the board plain, the others with their group."""
    if name in fusion.NXP_ALGORITHMS:
        return f"{name} · {NXP_GROUP}"
    if name in fusion.REFERENCE_ALGORITHMS:
        return f"{name} · reference"
    return name


_CHOICE_NAMES = {choice_label(name): name for name in CHOICES}


class FusionTab:
    """Algorithm and frame choice, the angles and state of the chosen one, the comparison and alignment."""

    def __init__(self, gui, pipeline: Pipeline, view: TabState) -> None:
        self.view = view
        snap = pipeline.snapshot()
        self.algorithm = gui.add_dropdown("Algorithm", options=tuple(_CHOICE_NAMES),
                                          initial_value=choice_label(snap.algorithm), hint=ALGORITHM_HINT)
        self.frame = gui.add_dropdown("Frame", options=fusion.FRAMES, initial_value=snap.frame)
        self.angles = gui.add_html("")
        self.comparison = gui.add_html("")
        with gui.add_folder("Compare with", expand_by_default=False):
            # one tick drives the ghost board, the table row and the angles chart's overlay alike
            self.compare = {}
            for group, names in GROUPS:
                gui.add_html(f"<div style='font-size:11px;color:#495057'>{esc(group)}</div>")
                for name in names:
                    if name in COMPARABLE:
                        self.compare[name] = gui.add_checkbox(name, initial_value=False,
                                                              hint=COMPARE_HINT.format(name=choice_label(name)))
        align = gui.add_button("Align with display", icon=viser.Icon.ARROW_UP)
        unalign = gui.add_button("Reset alignment")
        self.estimator_state = gui.add_html("")
        self.frame_notes = gui.add_html("")

        @self.algorithm.on_update
        def _(_e) -> None:
            name = _CHOICE_NAMES.get(self.algorithm.value, self.algorithm.value)
            if name != view.algorithm_seen:
                pipeline.post(Command("select_algorithm", {"name": name}))

        @self.frame.on_update
        def _(_e) -> None:
            if self.frame.value != view.frame_seen:
                pipeline.post(Command("select_frame", {"frame": self.frame.value}))

        for box in self.compare.values():
            box.on_update(lambda _e: view.set_ghosts(self.compared()))
        align.on_click(lambda _e: view.align())
        unalign.on_click(lambda _e: view.unalign())

    def compared(self) -> list[str]:
        """The algorithms ticked for comparison, in the folder's order."""
        return [name for name, box in self.compare.items() if box.value]

    def update(self, snap: StudioSnapshot) -> None:
        view = self.view
        # Show the pipeline's choice only when it changed (another tab, a command): a refresh that lands
        # between the user's pick and its callback must not put the old value back and lose the pick.
        if snap.algorithm != view.algorithm_seen:
            view.algorithm_seen = snap.algorithm
            self.algorithm.value = choice_label(snap.algorithm)
        if snap.frame != view.frame_seen:
            view.frame_seen = snap.frame
            self.frame.value = snap.frame
        self.angles.content, self.estimator_state.content = angles_html(snap)
        self.comparison.content = comparison_html(snap.orientations, snap.algorithm, self.compared())
        self.frame_notes.content = frame_notes_html(snap.frame)


def angles_html(snap: StudioSnapshot) -> tuple[str, str]:
    """(angles, state) of the selected algorithm as HTML (the state: gyro offset, flags, the magnetometer's
    status with its reason and since when); empty strings before it has an orientation."""
    o = snap.orientations.get(snap.algorithm)
    if o is None:
        return "", ""
    angles = (f"roll <b>{o.roll_deg:.1f}°</b> · pitch <b>{o.pitch_deg:.1f}°</b> · "
              f"yaw <b>{o.yaw_deg:.1f}°</b> · compass <b>{o.compass_deg:.1f}°</b>")
    state = []
    if o.gyro_offset_dps is not None:
        state.append("gyro offset " + ", ".join(f"{v:.2f}" for v in o.gyro_offset_dps)
                     + f" °/s in {frame_axes_text(o.frame)}")
    if o.flags.accel_rejected:
        state.append("accelerometer ignored (the board is accelerating)")
    ms = o.mag_status
    if ms is not None and ms.disturbed:
        since = f" since t = {ms.since_s:.1f} s" if ms.since_s is not None else ""
        state.append(f"<span style='color:#c92a2a'>heading held on the gyro{esc(since)}: "
                     f"{esc(ms.reason or 'magnetometer ignored')}</span>")
    if o.flags.at_rest:
        state.append("at rest")
    if o.flags.fast_rotation:
        rate = o.kalman.turn_rate_dps if o.kalman is not None else math.nan
        state.append(f"turning fast ({rate:.0f} °/s)")
    go = o.android_get_orientation_deg
    if go:
        state.append("getOrientation: " + ", ".join(f"{esc(k)} {v:.1f}°" for k, v in go.items()))
    return angles, " · ".join(state)
