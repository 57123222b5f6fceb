"""`studio run --rerun FILE.rrd`: a pipeline listener that writes the live session to a rerun recording.

Samples and orientations are buffered and sent column-wise (`send_columns`) about every `flush_s`
seconds, which costs next to nothing per sample (one row-wise `log` is ~230 µs). Link events, board
info and decode errors go to the `log` entity as TextLog right away. The entity layout, timelines and
blueprint are those of `studio export --to rrd` (studio.export.rerun_export); host_time counts from
the listener's creation. Stopping sends what is buffered, flushes and closes the file, on a helper
thread, so that `join(deadline)` (and `stop()`) return by their bound even if rerun's file sink stalls.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from studio.calibration.magnetic import MagCalibration
from studio.estimator_state import MagStatus
from studio.export import rerun_export as rx
from studio.fusion.estimator import MagStatusColumns
from studio.pipeline import Listener
from studio.samples import Orientation, Sample

_NAN3 = (math.nan, math.nan, math.nan)
log = logging.getLogger(__name__)


class RerunLiveListener(Listener):
    """Writes everything the reader thread sees to `path` (.rrd). Methods run on the reader thread.

    flush_s: how often buffered samples are sent, s (default 0.5). Longer: fewer, larger chunks (and
      more lost if the process is killed); shorter: fresher file, more calls.
    mag_points_per_s: raw magnetometer points kept per second of session for `mag/raw` (default 20).
      More: a denser cloud and a larger file.
    calibration: a magnetic calibration to draw as `mag/fit` (optional).

    Raises OSError when `path` cannot be written.
    """

    label = "The rerun export"

    def __init__(self, path: str | Path, flush_s: float = 0.5, mag_points_per_s: float = 20.0,
                 calibration: MagCalibration | None = None, recording_id: str | None = None) -> None:
        import rerun as rr

        self.path = Path(path)
        self.flush_s = flush_s
        self.mag_points_per_s = mag_points_per_s
        self._t0 = time.monotonic()
        self._last_flush = self._t0
        self._lock = threading.Lock()  # stop() may run on another thread than the reader
        self._rec = rr.RecordingStream(rx.APPLICATION_ID, recording_id=recording_id)
        self._rec.set_log_time_enabled(False)
        self._rec.set_log_tick_enabled(False)
        rx.open_rrd(self._rec, self.path, rx.default_blueprint(list(rx._ALGO_COLORS), rx.HOST_TIME))  # OSError
        self._rec.send_recording_name(f"live {time.strftime('%Y-%m-%d %H:%M:%S')}")
        self._send = rx.ColumnSender(self._rec)
        self._calibration = calibration
        self._layout_done = False
        self._closed = False
        self._closer: threading.Thread | None = None
        self._closer_lock = threading.Lock()
        self._next_mag_t = -math.inf
        self._last_status: dict[str, MagStatus | None] = {}  # each algorithm's last status already sent
        self.samples_sent = 0
        self.events_logged = 0
        self._clear()

    # ------------------------------------------------------------------ buffering
    def _clear(self) -> None:
        self._board_t: list[float] = []
        self._host_t: list[float] = []
        self._seq: list[int] = []
        self._vec: dict[str, list] = {k: [] for k in rx.VECTORS}
        self._has: dict[str, list] = {k: [] for k in rx.VECTORS}
        self._scalars: dict[str, list] = {k: [] for k in rx.SCALAR_ENTITIES}
        self._orient: dict[str, tuple[list[int], list, list, list, list]] = {}
        self._mag_rows: list[int] = []

    def _host(self, host_t_s: float | None) -> float:
        return (host_t_s if host_t_s is not None else time.monotonic()) - self._t0

    def on_sample(self, sample: Sample, orientations: Mapping[str, Orientation]) -> None:
        with self._lock:
            if self._closed:
                return
            row = len(self._board_t)
            self._board_t.append(math.nan if sample.t_s is None else sample.t_s)
            host = self._host(sample.host_t_s)
            self._host_t.append(host)
            self._seq.append(self.samples_sent + row)
            for k in rx.VECTORS:
                v = getattr(sample, k)
                self._has[k].append(v is not None)
                self._vec[k].append(_NAN3 if v is None else v)
            for k in rx.SCALAR_ENTITIES:
                v = getattr(sample, k)
                self._scalars[k].append(math.nan if v is None else v)
            if sample.mag_ut is not None and host >= self._next_mag_t:
                self._mag_rows.append(row)
                self._next_mag_t = host + 1.0 / self.mag_points_per_s
            for name, o in orientations.items():
                if name == "altitude":
                    continue
                rows, quats, angles, offsets, status = self._orient.setdefault(name, ([], [], [], [], []))
                rows.append(row)
                quats.append(o.quat_wxyz)
                angles.append((o.roll_deg, o.pitch_deg, o.yaw_deg, o.compass_deg))
                off = o.gyro_offset_dps
                offsets.append(_NAN3 if off is None else tuple(off))
                status.append(o.mag_status)
                if not self._layout_done:
                    self._first_layout(o.frame)
            now = time.monotonic()
            if now - self._last_flush >= self.flush_s:
                self._flush()
                self._last_flush = now

    def _first_layout(self, frame: str) -> None:
        import rerun as rr

        rx.log_static_layout(self._rec, frame, list(rx._ALGO_COLORS), rx.VECTORS)
        cal = self._calibration
        if cal is not None and cal.is_calibrated:
            center, half, quat = rx.ellipsoid_of(cal.hard_iron_ut, cal.soft_iron_inv, cal.field_ut)
            self._rec.log("mag/fit", rr.Ellipsoids3D(half_sizes=[half], centers=[center],
                                                     quaternions=[rr.Quaternion(xyzw=quat)], colors=[[90, 90, 255]],
                                                     fill_mode="majorwireframe"), static=True)
        self._layout_done = True

    def _flush(self) -> None:
        import rerun as rr

        n = len(self._board_t)
        if n == 0:
            return
        times = {rx.BOARD_TIME: np.array(self._board_t), rx.HOST_TIME: np.array(self._host_t),
                 rx.SAMPLE: np.array(self._seq, dtype=np.int64)}
        for k in rx.VECTORS:
            a = np.array(self._vec[k], dtype=float).reshape(n, 3)
            rows = np.nonzero(np.array(self._has[k]))[0]
            self._send.send(rx.SENSOR_ENTITIES[k], times, lambda i, a=a: rr.Scalars.columns(scalars=a[i]), rows)
        for k, entity in rx.SCALAR_ENTITIES.items():
            a = np.array(self._scalars[k], dtype=float)
            rows = np.nonzero(np.isfinite(a))[0]
            self._send.send(entity, times, lambda i, a=a: rr.Scalars.columns(scalars=a[i]), rows)
        for name, (rows, quats, angles, offsets, status) in self._orient.items():
            r = np.array(rows, dtype=np.int64)
            q = rx.xyzw_from_wxyz(np.array(quats, dtype=float))
            ang = np.array(angles, dtype=float).reshape(-1, 4)
            pos = np.arange(len(r))
            sub = {k: v[r] for k, v in times.items()}
            self._send.send(f"world/{name}", sub, lambda i, q=q: rr.Transform3D.columns(quaternion=q[i]), pos)
            self._send.send(f"orientation/{name}/angles_deg", sub,
                            lambda i, a=ang: rr.Scalars.columns(scalars=a[i]), pos)
            off = np.array(offsets, dtype=float).reshape(-1, 3)
            have = np.nonzero(np.isfinite(off).all(axis=1))[0]
            self._send.send(f"orientation/{name}/gyro_offset_dps", sub,
                            lambda i, a=off: rr.Scalars.columns(scalars=a[i]), have)
            if any(ms is not None for ms in status):  # as `studio export --to rrd` writes it
                cols = MagStatusColumns.of(status)
                rx.send_mag_status(self._send, name, sub, cols, cols.onsets(self._last_status.get(name)))
                self._last_status[name] = status[-1]
        if self._mag_rows:
            mag = np.array(self._vec["mag_ut"], dtype=float).reshape(n, 3)
            rows = np.array(self._mag_rows, dtype=np.int64)
            rows = rows[np.isfinite(mag[rows]).all(axis=1)]
            self._send.send("mag/raw", times, lambda i: rr.Points3D.columns(
                positions=mag[i], colors=np.tile([230, 60, 60], (len(i), 1)),
                radii=np.full(len(i), 0.4)).partition(np.ones(len(i), dtype=np.int64)), rows)
        self.samples_sent += n
        self._clear()

    # ------------------------------------------------------------------ events
    def on_event(self, item: Any) -> None:
        import rerun as rr

        d = rx.describe(item)
        if d is None:
            return
        with self._lock:
            if self._closed:
                return
            # set_time is per thread: set it on every call, the caller's thread may change
            self._rec.set_time(rx.HOST_TIME, duration=self._host(None))
            self._rec.set_time(rx.SAMPLE, sequence=self.samples_sent + len(self._board_t))
            t = getattr(item, "t_s", None)
            if t is not None and math.isfinite(t):
                self._rec.set_time(rx.BOARD_TIME, duration=t)
            else:
                self._rec.disable_timeline(rx.BOARD_TIME)
            self._rec.log(rx.LOG_ENTITY, rr.TextLog(d[0], level=d[1]))
            self.events_logged += 1

    def request_stop(self) -> None:
        """Starts sending what is buffered and closing the file; never blocks."""
        with self._closer_lock:
            if self._closer is None:
                self._closer = threading.Thread(target=self._close, name="studio-rerun-close", daemon=True)
                self._closer.start()

    def join(self, deadline_monotonic_s: float) -> bool:
        """Waits at most until the deadline for the file to be closed; True when it is."""
        self.request_stop()
        assert self._closer is not None
        self._closer.join(max(0.0, deadline_monotonic_s - time.monotonic()))
        return not self._closer.is_alive()

    def stop(self, timeout_s: float = 10.0) -> None:
        self.join(time.monotonic() + timeout_s)

    def _close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._flush()
                self._rec.flush()
            except Exception:  # what rerun could not take is lost; the file still gets closed
                log.exception("sending the last rerun data to %s failed", self.path)
            finally:
                self._rec.disconnect()
