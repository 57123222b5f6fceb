"""The snapshots the web layer draws: `StudioSnapshot` (everything) and `PoseSnapshot` (the poses only)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from studio.calibration.history import BoardHistory, HardIronChange
from studio.calibration.live_check import MagCheckView
from studio.calibration.other_board import OtherBoardFit
from studio.calibration.session import CalibrationView
from studio.magnetic_state import MagneticState
from studio.pipeline.notices import Notice
from studio.pipeline.reader import Reader
from studio.pipeline.recorder import Recording, RecordingView
from studio.pipeline.replay import replay_state
from studio.pipeline.windows import no_angle_history
from studio.samples import BoardInfo, Event, Orientation, Sample


@dataclass(frozen=True, slots=True)
class PoseSnapshot:
    """The little a pose refresh draws (60 times a second, for every board), without copying chart windows.

    Its fields are named as in StudioSnapshot, so whatever draws a pose takes either.
    """

    host_t_s: float
    algorithm: str
    frame: str
    orientations: Mapping[str, Orientation]
    samples_total: int = 0
    """Samples fused so far: a pose refresh tells from it how many samples arrived since the last one."""
    sample_host_t_s: float | None = None
    """When the newest fused sample reached this computer (time.monotonic(), s); None before one, or when
    its source gave no arrival time."""


@dataclass(frozen=True, slots=True)
class StudioSnapshot:
    """What the web layer draws, copied out of the reader thread's state."""

    host_t_s: float
    status: str
    device_url: str | None
    dialect: str | None
    board: BoardInfo | None
    algorithm: str
    frame: str
    algorithms: tuple[str, ...]
    samples_total: int
    rate_hz: float
    latest_sample: Sample | None
    orientations: Mapping[str, Orientation]
    chart: np.ndarray
    """Rows of CHART_COLUMNS (read-only), oldest first, covering `chart_window_s`."""
    mag_raw_ut: np.ndarray
    """Recent raw magnetometer readings, N×3 (read-only)."""
    link: Mapping[str, Any]
    events: tuple[Event, ...]
    """The most recent events (newest last)."""
    errors_total: int
    last_error: str | None
    calibration: CalibrationView
    replay: Mapping[str, Any] | None
    """position_s, duration_s, fraction, speed (None: max), paused, waiting_for_page, at_end, file (its
    name), note and markers (a tuple of Marker) — when the source is a recording."""
    recording: str | None
    """The file being recorded to, or None (`recording_view` has its figures)."""
    mag_points_ut: np.ndarray
    """The live calibrator's active raw points, N×3 (what the fit uses)."""
    notices: tuple[Notice, ...] = ()
    """The most recent notices (at most NOTICES_KEPT), oldest first."""
    recording_view: RecordingView | None = None
    """Elapsed time, size and markers of the recording in progress (None: not recording)."""
    reader_alive: bool = True
    """False once the reader thread has ended (stopped, or failed: the status then says why)."""
    handled_host_t_s: float | None = None
    """When the newest sample was decoded and fused (host monotonic s); see `behind_s`."""
    angle_history: np.ndarray = field(default_factory=no_angle_history)
    """Every algorithm's angles over the chart window (read-only): rows of ANGLE_HISTORY_COLUMNS — the chart
    time t_s (s, as `chart`'s) then roll, pitch, yaw in degrees per ANGLE_HISTORY_ALGORITHMS name (NaN where
    it gave none), oldest first, row for row with `chart`."""
    mag_check: MagCheckView | None = None
    """The live validity check of the magnetic calibration in use (None: none in use, or calibrating)."""
    mag_history: BoardHistory | None = None
    """This board's saved magnetic calibrations and their drift (None before the board is known)."""
    mag_change: HardIronChange | None = None
    """How far V of the calibration in use moved from the last saved one (None: nothing to compare)."""
    magnetic: MagneticState | None = None
    """The magnetic state every place shows, held against flicker (studio.magnetic_state); None before
    the selected algorithm has a pose (the page then words it from the calibration alone, unheld)."""
    mag_other_fit: OtherBoardFit | None = None
    """A stored calibration of another board that fits this board, which has none in use (offered by name)."""
    nxp_compiling: bool = False
    """NXP's numba kernels are still compiling (a first start on this computer): NXP's algorithms have no
    pose yet, the studio's own already run."""

    @property
    def behind_s(self) -> float:
        """How long after it was read the newest sample was handled, s: above a second or so, this machine
        cannot keep up with the boards and the page shows the past."""
        latest = self.latest_sample
        if self.handled_host_t_s is None or latest is None or latest.host_t_s is None:
            return 0.0
        return self.handled_host_t_s - latest.host_t_s

    @property
    def sample_host_t_s(self) -> float | None:
        """When the newest fused sample reached this computer (as `PoseSnapshot.sample_host_t_s`)."""
        return None if self.latest_sample is None else self.latest_sample.host_t_s


def pose_snapshot(r: Reader) -> PoseSnapshot:
    """The poses of what `r` fused (the caller holds the pipeline's lock)."""
    return PoseSnapshot(time.monotonic(), r.algorithm, r.frame, dict(r.orientations),
                        r.samples_total, None if r.latest is None else r.latest.host_t_s)


def studio_snapshot(r: Reader, recording: Recording, notices: tuple[Notice, ...], reader_alive: bool) -> StudioSnapshot:
    """Everything the page draws, copied out of the reader's state (the caller holds the pipeline's lock)."""
    cal, windows, device, recorder = r.calibration, r.windows, r.device, recording.current
    view, check = cal.session.view(), cal.check.view
    return StudioSnapshot(
        host_t_s=time.monotonic(),
        status=r.status,
        device_url=r.url,
        dialect=device.dialect if device else None,
        board=r.board,
        algorithm=r.algorithm,
        frame=r.frame,
        algorithms=r.bank.names,
        samples_total=r.samples_total,
        rate_hz=windows.rate.rate_hz(),
        latest_sample=r.latest,
        orientations=dict(r.orientations),
        chart=windows.chart.view(),
        angle_history=windows.angles.view(),
        mag_raw_ut=windows.mag_raw.view(),
        link={**(device.stats() if device else {}), "reconnects": r.reconnects,
              "not_fused": r.shed_total, **r.throughput.rates(), **windows.rate.jitter()},
        events=tuple(r.events[-20:]),
        errors_total=r.errors_total,
        last_error=r.last_error,
        calibration=view,
        recording=str(recorder.path) if recorder else None,
        recording_view=recorder.view() if recorder else None,
        replay=replay_state(device.transport, r.fused_to_end) if device is not None else None,
        mag_points_ut=cal.session.calibrator.points(),
        mag_check=check,
        magnetic=r.magnetic_hold.update(r.algorithm, r.orientations, view, check),
        mag_history=cal.mag_history,
        mag_change=cal.mag_change(),
        mag_other_fit=cal.other_fit,
        nxp_compiling=r.bank.nxp_compiling,
        notices=notices,
        reader_alive=reader_alive,
        handled_host_t_s=r.handled_host_t_s,
    )
