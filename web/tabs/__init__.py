"""The control panel's tabs, one module each: every tab owns its controls, their callbacks and its part of the snapshot.

A tab's `update(snap)` shows its part of a `StudioSnapshot`; its callbacks only post pipeline commands
(device state is shared by every browser tab) or change this browser tab's own view state (`TabState`).
"""
