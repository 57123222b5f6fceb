"""Sizes and rates of the live pipeline (`PipelineParams`)."""

from __future__ import annotations

from dataclasses import dataclass

from studio.calibration.live_check import LiveCheckParams


@dataclass(frozen=True, slots=True)
class PipelineParams:
    """Sizes and rates of the live pipeline."""

    chart_window_s: float = 10.0
    """Length of the rolling chart window, s (default 10)."""
    max_rate_hz: float = 1000.0
    """Highest sample rate the chart buffer is sized for, Hz (default 1000)."""
    mag_points: int = 2000
    """Raw magnetometer points kept for the sphere view (default 2000)."""
    poll_timeout_s: float = 0.05
    """How long one read waits for bytes, s; bounds command latency (default 0.05)."""
    reconnect_initial_s: float = 0.25
    """First reconnect delay after a link is lost, s; doubles up to `reconnect_max_s`."""
    reconnect_max_s: float = 4.0
    calibration_dir: str | None = None
    """Where per-board calibrations are stored (None: $STUDIO_CAL_DIR or the user's config folder)."""
    evaluation_window_s: float = 300.0
    """Raw history kept for noise and timing analysis, s (default 300: enough for Allan deviation to ~30 s)."""
    evaluation_rate_hz: float = 200.0
    """Highest sample rate the evaluation history is sized for, Hz; a faster board keeps a shorter window."""
    recordings_dir: str = "recordings"
    """Where recordings started from the page go; the page names the file, never the folder."""
    live_check: LiveCheckParams = LiveCheckParams()
    """How often, and on how many readings, the magnetic calibration in use is checked against the data."""
    read_max_bytes: int = 16384
    """Most bytes taken from the link per read (default 16384: ~2.5 s of a 100 Hz board in the native
    dialect). Reads come every `command_interval_s` even while earlier ones are still being fused, so this
    bounds one read's cost, not how late a recording starts; larger costs fewer calls."""
    command_interval_s: float = 0.05
    """While a long read is worked through, commands are taken and the link is read again this often, s
    (default 0.05): a machine that cannot keep up must not also ignore Stop or Record, or record late."""
    simulator_knows_its_iron: bool = False
    """A simulated board (sim://) starts with its own hard and soft iron as its magnetic calibration when
    none is stored for it, so it is calibrated from its first sample (`studio run` sets it; tests that
    calibrate a simulated board leave it off)."""
    max_behind_s: float = 5.0
    """Samples still unfused this long after they were read are dropped and counted, s (default 5): the
    page shows at most this much of the past, and the backlog of a too-slow machine stays bounded."""
