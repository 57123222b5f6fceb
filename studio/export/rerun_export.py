"""`studio export --to rrd`: a recording as a rerun (0.41) .rrd file, logged column-wise, with a default blueprint.

Timelines: `board_time` (the board's clock, s), `host_time` (host seconds since the recording started)
and `sample` (the sample's index in the recording, so every row has a time even when the source has
neither clock). A row is on every timeline its sample has.

Entities (the same layout as the live listener, studio.export.rerun_live):
- `imu/accel_g`, `imu/gyro_dps`, `imu/mag_ut`: calibrated readings as Scalars (series x, y, z);
  `imu/raw/...` the decoded readings of each sensor that a calibration changed; `imu/pressure_pa`,
  `imu/temperature_c` when present.
- `world/<algorithm>`: the pose as Transform3D (quaternion, device → global frame) with a board-shaped
  box; `world` carries the global frame's view coordinates (NED: x north, y east, z down; ENU).
  `orientation/<algorithm>/angles_deg` (roll, pitch, yaw, compass) and, for Kalman filters and the
  reference algorithms (vqf, fusion and their 6-D forms),
  `orientation/<algorithm>/gyro_offset_dps`; for the algorithms that judge the field (kalman9, vqf,
  fusion), `orientation/<algorithm>/mag_disturbed` (1 while a magnetic disturbance holds the heading on
  the gyro, else 0), `.../mag_disturbed_since_s` (while disturbed: the sample time it began) and
  `.../mag_disturbed_reason` (TextLog, the reason in words where a disturbance begins or its cause
  changes); with `altitude` asked for, `orientation/altitude/altitude_m`.
- `mag/raw`: raw magnetometer points (evenly subsampled), one point per row at its sample's time, so the
  cloud fills up as the time cursor moves; `mag/calibrated` and `mag/fit` (Ellipsoids3D of
  {m : |invW·(m − V)| = B}) when a magnetic calibration is known.
- `log`: board info, link events, recording marks and decode errors as TextLog.

Quaternions are w, x, y, z everywhere in the studio and converted to rerun's x, y, z, w only here.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from studio.export.progress import SILENT, Progress
from studio.export.session import VECTORS, Session, fuse
from studio.fusion.estimator import MagStatusColumns

APPLICATION_ID = "sensor_fusion_studio"
BOARD_TIME, HOST_TIME, SAMPLE = "board_time", "host_time", "sample"
SENSOR_ENTITIES = {"accel_g": "imu/accel_g", "gyro_dps": "imu/gyro_dps", "mag_ut": "imu/mag_ut"}
RAW_ENTITIES = {k: f"imu/raw/{k}" for k in VECTORS}
SCALAR_ENTITIES = {"pressure_pa": "imu/pressure_pa", "temperature_c": "imu/temperature_c"}
LOG_ENTITY = "log"
ROWS_PER_SEND = 50000
BOARD_HALF_SIZES_BOARD_AXES = (0.040, 0.025, 0.004)
"""Half sizes of the drawn board in m along board x, y, z (a 80 × 50 mm board)."""
_AXIS_COLORS = [[230, 60, 60], [60, 170, 60], [60, 100, 230]]
_ALGO_COLORS = {"tilt": [200, 160, 40], "compass2d": [160, 90, 200], "gyro": [120, 120, 120],
                "ecompass": [40, 150, 200], "kalman6": [230, 120, 40], "kalman9": [30, 140, 70],
                "vqf": [200, 60, 120], "vqf6d": [230, 140, 180], "fusion": [60, 90, 200], "fusion6d": [130, 160, 230]}
_OFFSET_ALGORITHMS = {"kalman6", "kalman9", "vqf", "vqf6d", "fusion", "fusion6d"}
"""The estimators with a gyro offset estimate (`orientation/<algorithm>/gyro_offset_dps`)."""
_QUIET_EVENTS = {"debug", "angular_rate", "angles", "altitude", "kalman", "mag_buffer", "uni", "accel_cal"}
"""Per-packet event kinds of the NXP and MotionCal streams: data, not news, so not written to the log."""


def xyzw_from_wxyz(q: np.ndarray) -> np.ndarray:
    """(N, 4) studio quaternions (w, x, y, z) in rerun's order (x, y, z, w)."""
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    return q[:, [1, 2, 3, 0]]


def _quat_wxyz_from_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    from studio.rotations import quat_from_matrix

    return tuple(float(c) for c in quat_from_matrix(r))  # type: ignore[return-value]


def ellipsoid_of(hard_iron_ut: Sequence[float], soft_iron_inv: Sequence[Sequence[float]], field_ut: float):
    """(center, half_sizes, quaternion xyzw) of the raw-field surface {m : |invW·(m − V)| = B}.

    m = V + W·B·u over unit vectors u, W = invW⁻¹; with W = U·S·Vᵀ the surface is U·diag(B·S)·sphere.
    """
    w = np.linalg.inv(np.asarray(soft_iron_inv, dtype=float))
    u, s, _ = np.linalg.svd(w)
    if np.linalg.det(u) < 0:
        u[:, 2] = -u[:, 2]
    q = _quat_wxyz_from_matrix(u)
    return (np.asarray(hard_iron_ut, dtype=float), s * float(field_ut),
            np.array([q[1], q[2], q[3], q[0]], dtype=float))


def world_view_coordinates(frame: str):
    import rerun as rr

    return rr.ViewCoordinates.FRD if frame == "NED" else rr.ViewCoordinates.RFU


def board_half_sizes(frame: str) -> list[float]:
    """The board's half sizes in the frame's device axes (NED swaps board x and y)."""
    x, y, z = BOARD_HALF_SIZES_BOARD_AXES
    return [y, x, z] if frame == "NED" else [x, y, z]


def default_blueprint(algorithms: Sequence[str], time_line: str = BOARD_TIME):
    """The layout a viewer opens with: pose and magnetometer in 3D, sensor and angle charts, the link log."""
    import rerun.blueprint as rrb

    everything = rrb.VisibleTimeRange(time_line, start=rrb.TimeRangeBoundary.infinite(),
                                      end=rrb.TimeRangeBoundary.cursor_relative())
    charts = [rrb.TimeSeriesView(name="Accelerometer (g)", origin="imu/accel_g"),
              rrb.TimeSeriesView(name="Gyroscope (°/s)", origin="imu/gyro_dps"),
              rrb.TimeSeriesView(name="Magnetometer (µT)", origin="imu/mag_ut")]
    if algorithms:
        charts.append(rrb.TimeSeriesView(name="Orientation (°)", origin="orientation",
                                         contents=[f"orientation/{a}/angles_deg" for a in algorithms]))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(name="Pose", origin="world"),
                         rrb.Spatial3DView(name="Magnetometer", origin="mag", time_ranges=everything),
                         rrb.TextLogView(name="Link log", origin=LOG_ENTITY), row_shares=[3, 3, 1]),
            rrb.Vertical(*charts),
            column_shares=[1, 1]),
        rrb.TimePanel(timeline=time_line),
        collapse_panels=False)


def open_rrd(rec: Any, path: str | Path, blueprint: Any) -> None:
    """Attaches the file sink; an unwritable path raises OSError (rerun raises RuntimeError)."""
    try:
        rec.save(str(path), default_blueprint=blueprint)
    except RuntimeError as exc:
        raise OSError(str(exc)) from None


# ------------------------------------------------------------------------------------------- column helper

def seconds_to_ns(t_s: np.ndarray) -> np.ndarray:
    """Seconds as timedelta64[ns], rounded (rerun would truncate a float: 0.010004 s → 10003999 ns)."""
    return np.round(np.asarray(t_s, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")


class ColumnSender:
    """Sends rows to one recording stream with `send_columns`, on the timelines each row has."""

    def __init__(self, rec: Any) -> None:
        self.rec = rec

    def send(self, entity: str, times: Mapping[str, np.ndarray], columns_for, rows: np.ndarray | None = None) -> int:
        """Sends the rows `rows` (default: all) of `columns_for(row_indices)`; returns the rows sent.

        `times` maps a timeline to float seconds (board_time, host_time; NaN = not on it) or ints
        (sample). Rows are grouped by which timelines they have, one `send_columns` per group and block.
        """
        import rerun as rr

        n = len(next(iter(times.values())))
        rows = np.arange(n) if rows is None else np.asarray(rows)
        if len(rows) == 0:
            return 0
        masks = {}
        for name, values in times.items():
            v = np.asarray(values)
            masks[name] = np.isfinite(v[rows]) if v.dtype.kind == "f" else np.ones(len(rows), bool)
        key = np.zeros(len(rows), dtype=np.int64)
        names = list(times)
        for bit, name in enumerate(names):
            key |= masks[name].astype(np.int64) << bit
        sent = 0
        for combo in np.unique(key):
            group = rows[key == combo]
            timelines = [nm for bit, nm in enumerate(names) if combo >> bit & 1]
            if not timelines:
                continue
            for start in range(0, len(group), ROWS_PER_SEND):
                idx = group[start:start + ROWS_PER_SEND]
                indexes = []
                for nm in timelines:
                    v = np.asarray(times[nm])[idx]
                    if v.dtype.kind == "f":
                        indexes.append(rr.TimeColumn(nm, duration=seconds_to_ns(v)))
                    else:
                        indexes.append(rr.TimeColumn(nm, sequence=v.astype(np.int64)))
                self.rec.send_columns(entity, indexes=indexes, columns=columns_for(idx))
                sent += len(idx)
        return sent


def log_static_layout(rec: Any, frame: str, algorithms: Iterable[str], sensors: Iterable[str],
                      raw_sensors: Iterable[str] = ()) -> None:
    """The static parts: view coordinates, boards, series names and colours."""
    import rerun as rr

    rec.log("world", world_view_coordinates(frame), static=True)
    for alg in algorithms:
        rec.log(f"world/{alg}", rr.Boxes3D(half_sizes=[board_half_sizes(frame)], colors=[_ALGO_COLORS.get(alg,
                [150, 150, 150])], fill_mode="solid", labels=[alg]), static=True)
        rec.log(f"orientation/{alg}/angles_deg", rr.SeriesLines(names=[f"{alg} roll", f"{alg} pitch", f"{alg} yaw",
                f"{alg} compass"]), static=True)
        if alg in _OFFSET_ALGORITHMS:
            rec.log(f"orientation/{alg}/gyro_offset_dps", rr.SeriesLines(names=["x", "y", "z"], colors=_AXIS_COLORS),
                    static=True)
    for k in sensors:
        rec.log(SENSOR_ENTITIES[k], rr.SeriesLines(names=["x", "y", "z"], colors=_AXIS_COLORS), static=True)
    for k in raw_sensors:
        rec.log(RAW_ENTITIES[k], rr.SeriesLines(names=["x raw", "y raw", "z raw"], colors=_AXIS_COLORS), static=True)


def describe(item: Any) -> tuple[str, str] | None:
    """(text, level) for the link log, or None for per-packet data events."""
    from firmware_protocol.errors import DecodeError
    from studio.samples import BoardInfo, Event

    if isinstance(item, DecodeError):
        where = f" at byte {item.offset}" if item.offset is not None else ""
        return f"decode error ({item.code}){where}: {item.detail}", "WARN"
    if isinstance(item, BoardInfo):
        parts = [item.name or "board", f"dialect {item.dialect}"]
        if item.firmware:
            parts.append(f"firmware {item.firmware}")
        if item.rate_hz:
            parts.append(f"{item.rate_hz:g} Hz")
        if item.frame:
            parts.append(f"frame {item.frame}")
        return "board: " + ", ".join(parts), "INFO"
    if isinstance(item, Event):
        if item.kind in _QUIET_EVENTS:
            return None
        level = "ERROR" if item.kind == "error" else "WARN" if item.fields.get("state") == "lost" else "INFO"
        return f"{item.kind}: {json.dumps(dict(item.fields), default=str, sort_keys=True)}", level
    if isinstance(item, Mapping):
        return f"mark: {json.dumps(dict(item), default=str, sort_keys=True)}", "INFO"
    return None


# ------------------------------------------------------------------------------------------- export

@dataclass(frozen=True)
class RrdSummary:
    """What an rrd export wrote."""

    samples: int
    pose_rows: dict[str, int]
    """Rows of world/<algorithm> per algorithm (samples where the estimator had an orientation)."""
    mag_points: int
    log_rows: int


def subsample(rows: np.ndarray, limit: int) -> np.ndarray:
    """At most `limit` of `rows`, evenly spread, first and last kept."""
    if len(rows) <= limit:
        return rows
    return rows[np.unique(np.linspace(0, len(rows) - 1, limit).round().astype(int))]


def export_rrd(session: Session, path: str | Path, algorithms: Sequence[str], frame: str,
               progress: Progress = SILENT, mag_points: int = 5000, recording_id: str | None = None) -> RrdSummary:
    """Writes `session` to a rerun .rrd at `path` (column-wise; the file is complete when this returns)."""
    import rerun as rr

    want_altitude = "altitude" in algorithms
    algorithms = [a for a in algorithms if a != "altitude"]  # no pose: its height is a scalar below
    n = len(session)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    main_time = BOARD_TIME if np.isfinite(session.t_s).any() else HOST_TIME if np.isfinite(
        session.host_t_s).any() else SAMPLE
    open_rrd(rec, path, default_blueprint(algorithms, main_time))
    try:
        rec.send_recording_name(session.path.name)
        header = {k: v for k, v in session.header.items() if k != "calibration"}
        rec.send_property("studio", rr.AnyValues(header=json.dumps(header, default=str),
                                                 calibration=session.calibration.source))
        sensors = [k for k in VECTORS if session.present[k].any()]
        raw_sensors = [k for k in sensors if k.split("_")[0] in session.calibration.applied]
        log_static_layout(rec, frame, algorithms, sensors, raw_sensors)
        times = {BOARD_TIME: session.t_s, HOST_TIME: session.host_t_s, SAMPLE: np.arange(n, dtype=np.int64)}
        send = ColumnSender(rec)
        task = progress.task("writing rrd", len(sensors) + 2 * len(algorithms) + 2)

        for k in sensors:
            rows = np.nonzero(session.present[k])[0]
            send.send(SENSOR_ENTITIES[k], times, lambda i, a=session.cal[k]: rr.Scalars.columns(scalars=a[i]), rows)
            if k in raw_sensors:
                send.send(RAW_ENTITIES[k], times, lambda i, a=session.raw[k]: rr.Scalars.columns(scalars=a[i]), rows)
            task.advance(1)
        for k, entity in SCALAR_ENTITIES.items():
            rows = np.nonzero(np.isfinite(session.raw[k]))[0]
            send.send(entity, times, lambda i, a=session.raw[k]: rr.Scalars.columns(scalars=a[i]), rows)

        pose_rows: dict[str, int] = {}
        for alg in algorithms:
            res, est = fuse(session, alg, frame)
            task.advance(1)
            ok = np.nonzero(np.isfinite(res.quat_wxyz).all(axis=1))[0]
            q = xyzw_from_wxyz(res.quat_wxyz)
            pose_rows[alg] = send.send(f"world/{alg}", times,
                                       lambda i, q=q: rr.Transform3D.columns(quaternion=q[i]), ok)
            send.send(f"orientation/{alg}/angles_deg", times,
                      lambda i, a=res.angles_deg: rr.Scalars.columns(scalars=a[i]), ok)
            if res.gyro_offset_dps is not None:
                send.send(f"orientation/{alg}/gyro_offset_dps", times,
                          lambda i, a=res.gyro_offset_dps: rr.Scalars.columns(scalars=a[i]), ok)
            if res.mag_status is not None:  # the algorithms that judge the field: why the heading holds
                send_mag_status(send, alg, times, res.mag_status, res.mag_status.onsets())
            task.advance(1)

        if want_altitude and np.isfinite(session.raw["pressure_pa"]).any():
            res, _ = fuse(session, "altitude", frame)
            h = res.columns["altitude_m"]
            send.send("orientation/altitude/altitude_m", times, lambda i: rr.Scalars.columns(scalars=h[i]),
                      np.nonzero(np.isfinite(h))[0])
        points = _log_magnetics(rec, send, session, times, mag_points)
        task.advance(1)
        log_rows = _log_events(send, session)
        task.advance(1)
        task.done()
        return RrdSummary(n, pose_rows, points, log_rows)
    finally:
        rec.flush()
        rec.disconnect()


def _log_magnetics(rec: Any, send: ColumnSender, session: Session, times, limit: int) -> int:
    import rerun as rr

    have = np.nonzero(session.present["mag_ut"] & np.isfinite(session.raw["mag_ut"]).all(axis=1))[0]
    rows = subsample(have, limit)
    if not len(rows):
        return 0
    one_each = np.ones(len(rows), dtype=np.int64)
    raw = session.raw["mag_ut"]
    send.send("mag/raw", times, lambda i: rr.Points3D.columns(positions=raw[i], colors=np.tile([230, 60, 60],
              (len(i), 1)), radii=np.full(len(i), 0.4)).partition(one_each[:len(i)]), rows)
    cal = session.calibration.magnetic
    if cal is not None:
        calibrated = session.cal["mag_ut"]
        send.send("mag/calibrated", times, lambda i: rr.Points3D.columns(positions=calibrated[i], colors=np.tile(
            [60, 100, 230], (len(i), 1)), radii=np.full(len(i), 0.4)).partition(one_each[:len(i)]), rows)
        center, half, quat = ellipsoid_of(cal.hard_iron_ut, cal.soft_iron_inv, cal.field_ut)
        rec.log("mag/fit", rr.Ellipsoids3D(half_sizes=[half], centers=[center], quaternions=[rr.Quaternion(xyzw=quat)],
                                           colors=[[90, 90, 255]], fill_mode="majorwireframe"), static=True)
        rec.log("mag/sphere", rr.Ellipsoids3D(half_sizes=[[cal.field_ut] * 3], colors=[[60, 100, 230]],
                                              fill_mode="majorwireframe"), static=True)
    return len(rows)


def send_mag_status(send: ColumnSender, name: str, times: Mapping[str, np.ndarray], status: MagStatusColumns,
                    reason_rows: np.ndarray) -> None:
    """One algorithm's `MagStatusColumns` (the file export's and the live listener's): the 1/0 flag on every
    row with an orientation, the disturbance's start time on its rows, its reason as text on `reason_rows`."""
    import rerun as rr

    flag, since, reason = status.disturbed, status.since_s, status.reason
    send.send(f"orientation/{name}/mag_disturbed", times, lambda i: rr.Scalars.columns(scalars=flag[i]),
              np.flatnonzero(np.isfinite(flag)))
    send.send(f"orientation/{name}/mag_disturbed_since_s", times, lambda i: rr.Scalars.columns(scalars=since[i]),
              np.flatnonzero(np.isfinite(since)))
    send.send(f"orientation/{name}/mag_disturbed_reason", times,
              lambda i: rr.TextLog.columns(text=list(reason[i]), level=["WARN"] * len(i)), reason_rows)


def _log_events(send: ColumnSender, session: Session) -> int:
    import rerun as rr

    texts, levels, board_t, host_t, seq = [], [], [], [], []
    header = {k: v for k, v in session.header.items() if k != "calibration"}
    if header:
        texts.append(f"recording: {json.dumps(header, default=str, sort_keys=True)}")
        levels.append("INFO")
        board_t.append(math.nan)
        host_t.append(0.0)
        seq.append(0)
    for logged in session.events:
        d = describe(logged.item)
        if d is None:
            continue
        texts.append(d[0])
        levels.append(d[1])
        board_t.append(math.nan if logged.t_s is None else logged.t_s)
        host_t.append(math.nan if logged.host_t_s is None else logged.host_t_s)
        seq.append(logged.sample_index)
    summary = session.damage_summary()
    if summary:
        texts.append(summary)
        levels.append("WARN")
        board_t.append(float(np.nanmax(session.t_s)) if np.isfinite(session.t_s).any() else math.nan)
        host_t.append(float(np.nanmax(session.host_t_s)) if np.isfinite(session.host_t_s).any() else math.nan)
        seq.append(len(session))
    if not texts:
        return 0
    times = {BOARD_TIME: np.array(board_t), HOST_TIME: np.array(host_t), SAMPLE: np.array(seq, dtype=np.int64)}
    text_a, level_a = np.array(texts, dtype=object), np.array(levels, dtype=object)
    return send.send(LOG_ENTITY, times, lambda i: rr.TextLog.columns(text=list(text_a[i]), level=list(level_a[i])))


# ------------------------------------------------------------------------------------------- reading back

def read_rrd(path: str | Path) -> dict[str, list]:
    """Every data chunk of an .rrd as pyarrow RecordBatches, by entity path (rerun.chunk, no datafusion)."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        out.setdefault(str(chunk.entity_path), []).append(chunk.to_record_batch())
    return out


def column_array(batches: Sequence, column: str, width: int) -> np.ndarray:
    """A list column (e.g. 'Scalars:scalars', 'Transform3D:quaternion') of batches as an (N, width) array."""
    import pyarrow as pa
    import pyarrow.compute as pc

    parts = []
    for rb in batches:
        if column not in rb.schema.names:
            continue
        col = rb.column(column)
        while pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type) or \
                pa.types.is_large_list(col.type):
            col = pc.list_flatten(col)
        parts.append(col.to_numpy(zero_copy_only=False).reshape(-1, width))
    return np.vstack(parts) if parts else np.zeros((0, width))


def index_array(batches: Sequence, timeline: str) -> np.ndarray:
    """A timeline column of batches: seconds (float) for durations, ints for sequences."""
    parts = []
    for rb in batches:
        if timeline not in rb.schema.names:
            continue
        v = rb.column(timeline).to_numpy(zero_copy_only=False)
        if v.dtype.kind == "m":
            v = v.astype("timedelta64[ns]").astype(np.int64) / 1e9
        parts.append(v)
    return np.concatenate(parts) if parts else np.zeros(0)
