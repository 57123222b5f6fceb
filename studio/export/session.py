"""A recording read for export: every intact sample as arrays (raw and calibrated), its events, and where reading stopped.

`load_session(path)` decodes a studio recording (or a plain raw-byte file) once, with the recording's
dialect, and keeps:
- per-sample arrays: board time, host time, raw readings as decoded (board axes, physical units) and the
  same readings calibrated with the header's calibration (or `--calibration FILE`);
- events (board info, link events, marks, decode errors) with the sample index they came before;
- the read report: damaged stretches are skipped, and the end of the last intact record is known, so a
  truncated file exports everything before the damage and says where it stopped.

Calibrations are applied the way they are written: mag_cal = invW · (mag_raw − V),
accel_cal = R0ᵀ · invW · (accel_raw − V), gyro_cal = gyro_raw − offset. Without one, the calibrated
arrays are the raw ones (`Session.calibration.applied` is empty).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from firmware_protocol.errors import DecodeError
from studio import recording
from studio.calibration.accel import AccelCalibration
from studio.calibration.gyro import GyroOffset
from studio.calibration.magnetic import MagCalibration
from studio.export.progress import SILENT, Progress
from studio.samples import BoardInfo, Event, Sample

VECTORS = ("accel_g", "gyro_dps", "mag_ut")
SCALARS = ("pressure_pa", "temperature_c")
_NAN3 = (math.nan, math.nan, math.nan)


class ExportError(Exception):
    """The input cannot be exported; the message is one line for people."""


# ----------------------------------------------------------------------------------------------- calibration

@dataclass(frozen=True)
class ExportCalibration:
    """The calibrations applied to an export, and where they came from."""

    magnetic: MagCalibration | None = None
    accel: AccelCalibration | None = None
    gyro: GyroOffset | None = None
    source: str = "none"
    """"header", the calibration file's path, or "none"."""

    @property
    def applied(self) -> tuple[str, ...]:
        """Names of the sensors that get calibrated ("accel", "gyro", "mag")."""
        out = []
        if self.accel is not None:
            out.append("accel")
        if self.gyro is not None:
            out.append("gyro")
        if self.magnetic is not None:
            out.append("mag")
        return tuple(out)

    def apply(self, raw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Calibrated copies of the (N, 3) raw arrays (NaN rows stay NaN)."""
        out = {k: np.array(v, dtype=float, copy=True) for k, v in raw.items()}
        if self.accel is not None and len(out["accel_g"]):
            out["accel_g"] = self.accel.apply_array(out["accel_g"])
        if self.gyro is not None and len(out["gyro_dps"]):
            out["gyro_dps"] = out["gyro_dps"] - np.asarray(self.gyro.offset_dps)
        if self.magnetic is not None and len(out["mag_ut"]):
            out["mag_ut"] = self.magnetic.apply_array(out["mag_ut"])
        return out


def _section(obj: Mapping[str, Any], *names: str) -> Mapping[str, Any] | None:
    """A calibration section in any of the shapes the studio writes: the store file's
    {"sections": {name: {"current": {...}}}}, a bare {name: {"current": ...}} or {name: {...}}."""
    sections = obj.get("sections") if isinstance(obj.get("sections"), Mapping) else obj
    for name in names:
        sec = sections.get(name)
        if isinstance(sec, Mapping):
            cur = sec.get("current")
            return cur if isinstance(cur, Mapping) else sec
    return None


def calibration_from_json(obj: Any, source: str) -> ExportCalibration:
    """The calibrations in a per-board calibration object; ValueError (one line) when one is malformed.

    Accepts the per-board file of studio/calibration/store.py (sections "magnetic", "accel", "gyro"),
    the same sections without the "sections" wrapper, or a bare magnetic calibration (`to_json` output).
    """
    if not isinstance(obj, Mapping):
        raise ValueError("calibration is not a JSON object")
    mag_obj = _section(obj, "magnetic", "mag")
    if mag_obj is None and "hard_iron_ut" in obj:
        mag_obj = obj
    accel_obj = _section(obj, "accel", "accelerometer")
    gyro_obj = _section(obj, "gyro")
    mag = MagCalibration.from_json(dict(mag_obj)) if mag_obj is not None else None
    if mag is not None and not mag.is_calibrated:
        mag = None  # NXP's power-on default (V = 0, invW = I) changes nothing; say "no calibration" honestly
    accel = AccelCalibration.from_json(accel_obj) if accel_obj is not None else None
    if accel is not None and accel.model == 0 and accel == AccelCalibration.identity():
        accel = None
    gyro = GyroOffset.from_json(gyro_obj) if gyro_obj is not None else None
    return ExportCalibration(mag, accel, gyro, source if (mag or accel or gyro) else "none")


def load_calibration_file(path: str | Path) -> ExportCalibration:
    """Reads a per-board calibration JSON file; raises ExportError with a one-line reason."""
    try:
        obj = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ExportError(f"{path}: no such calibration file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ExportError(f"{path}: unreadable calibration file ({type(exc).__name__}: {exc})") from None
    try:
        cal = calibration_from_json(obj, str(path))
    except ValueError as exc:
        raise ExportError(f"{path}: {exc}") from None
    if not cal.applied:
        raise ExportError(f"{path}: no magnetic, accel or gyro calibration in it")
    return cal


# ----------------------------------------------------------------------------------------------- session

@dataclass(frozen=True)
class LoggedItem:
    """An event of the stream, placed in time: before sample `sample_index` (the count of samples before it)."""

    sample_index: int
    host_t_s: float | None
    t_s: float | None
    item: BoardInfo | Event | DecodeError | dict
    """A decoded value, or a recording mark's JSON (dict)."""


@dataclass
class Session:
    """Everything an exporter needs from one recording (arrays are read-only by convention)."""

    path: Path
    header: dict[str, Any]
    is_recording: bool
    dialect: str | None
    board: BoardInfo | None
    """The last board info seen (None when the stream never said)."""
    t_s: np.ndarray
    """(N,) board time as decoded, NaN where the source has none."""
    host_t_s: np.ndarray
    """(N,) host seconds since the recording started, NaN for plain raw files."""
    raw: dict[str, np.ndarray]
    """accel_g, gyro_dps, mag_ut as (N, 3) (NaN rows: no reading); pressure_pa, temperature_c as (N,)."""
    present: dict[str, np.ndarray]
    """(N,) bool per vector: the sample carried that sensor (even when its value is not finite)."""
    cal: dict[str, np.ndarray]
    """Calibrated accel_g, gyro_dps, mag_ut (equal to raw when nothing is calibrated)."""
    calibration: ExportCalibration
    events: list[LoggedItem]
    board_quat_wxyz: np.ndarray
    """(N, 4) the board's own orientation when its protocol carries one (NaN rows otherwise)."""
    file_bytes: int
    intact_end: int
    """Byte offset just after the last intact record (or the file size for raw files)."""
    report: recording.ReadReport | None
    decode_errors: int
    header_error: str | None = None
    _fusion_inputs: tuple | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def frame(self) -> str | None:
        return self.board.frame if self.board is not None else None

    @property
    def damaged(self) -> bool:
        """True when part of the file could not be read (damage, truncation or a missing closing record)."""
        if self.report is None:
            return False
        return bool(self.report.damaged_at) or not self.report.clean_end

    def damage_summary(self) -> str | None:
        """One line saying where reading stopped and what was skipped, or None for a clean file."""
        if not self.damaged:
            return None
        r = self.report
        assert r is not None
        parts = [f"{self.path}: read {r.records} intact records, up to byte {self.intact_end} of {self.file_bytes}"]
        if r.damaged_at:
            where = ", ".join(str(o) for o in r.damaged_at[:5]) + (" ..." if len(r.damaged_at) > 5 else "")
            parts.append(f"skipped {r.damaged_bytes} damaged bytes at byte {where} ({r.damaged_records} damaged "
                         f"record{'s' if r.damaged_records != 1 else ''})")
        if not r.clean_end:
            parts.append("no closing record (the recording was cut short)")
        return "; ".join(parts) + f"; exported the {len(self)} samples that were intact"

    def fusion_inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, accel, gyro, mag, pressure, temperature) for `update_batch`, exactly as `studio fuse` builds them.

        Calibrated readings; a present but non-finite vector becomes an all-inf row (the estimator drops
        and counts it); a sample without time gets the previous time plus 0.01 s, as the live clock does.
        """
        if self._fusion_inputs is None:
            t = _fusion_time(self.t_s)
            vecs = []
            for k in VECTORS:
                v = self.cal[k].copy()
                bad = self.present[k] & ~np.isfinite(v).all(axis=1)
                v[bad] = math.inf
                vecs.append(v)
            self._fusion_inputs = (t, vecs[0], vecs[1], vecs[2], self.raw["pressure_pa"], self.raw["temperature_c"])
        return self._fusion_inputs


def _fusion_time(t_s: np.ndarray, nominal_dt_s: float = 0.01) -> np.ndarray:
    t = t_s.copy()
    missing = np.isnan(t)
    if not missing.any():
        return t
    prev = None
    for i in range(len(t)):
        if missing[i]:
            t[i] = 0.0 if prev is None else prev + nominal_dt_s
        if math.isfinite(t[i]):
            prev = t[i]
    return t


def _iter_chunks(path: Path, is_rec: bool, report: list):
    """(kind, host_t_s, payload, end_offset) for the records of a recording or the chunks of a raw file."""
    if is_rec:
        for rec in recording.iter_records(path, report):
            yield rec.kind, rec.host_t_s, rec.payload, rec.end
        return
    pos = 0
    with open(path, "rb") as f:
        while chunk := f.read(recording.RAW_CHUNK_BYTES):
            pos += len(chunk)
            yield recording.DATA, None, chunk, pos


def load_session(path: str | Path, calibration: ExportCalibration | None = None, dialect: str | None = None,
                 progress: Progress = SILENT) -> Session:
    """Decodes `path` once. `calibration` overrides the header's; `dialect` overrides the header's
    (None: the header's, else auto-detection). Raises ExportError for a missing or unreadable file."""
    from studio.device import decoder_for

    path = Path(path)
    if path.is_dir():
        raise ExportError(f"{path} is a directory, not a recording")
    try:
        size = path.stat().st_size
        is_rec = recording.is_recording(path)
    except FileNotFoundError:
        raise ExportError(f"{path}: no such file") from None
    except OSError as exc:
        raise ExportError(f"cannot read {path}: {exc}") from None
    header: dict[str, Any] = {}
    header_error = None
    decoder = None
    report: list = []
    t_l: list[float] = []
    host_l: list[float] = []
    vec_l: dict[str, list] = {k: [] for k in VECTORS}
    has_l: dict[str, list] = {k: [] for k in VECTORS}
    sca_l: dict[str, list] = {k: [] for k in SCALARS}
    quat_l: list = []
    events: list[LoggedItem] = []
    board: BoardInfo | None = None
    errors = 0
    intact_end = len(recording.MAGIC) if is_rec else 0
    last_t: float | None = None
    task = progress.task(f"reading {path.name}", size)
    done = 0
    nan4 = (math.nan,) * 4

    def take(items, host_t_s):
        nonlocal board, errors, last_t
        for item in items:
            if isinstance(item, Sample):
                t_l.append(math.nan if item.t_s is None else item.t_s)
                host = item.host_t_s if item.host_t_s is not None else host_t_s
                host_l.append(math.nan if host is None else host)
                for k in VECTORS:
                    v = getattr(item, k)
                    has_l[k].append(v is not None)
                    vec_l[k].append(_NAN3 if v is None else v)
                for k in SCALARS:
                    v = getattr(item, k)
                    sca_l[k].append(math.nan if v is None else v)
                quat_l.append(nan4 if item.quat_wxyz is None else item.quat_wxyz)
                if item.t_s is not None:
                    last_t = item.t_s
                continue
            if isinstance(item, DecodeError):
                errors += 1
            elif isinstance(item, BoardInfo):
                board = item
            t_item = getattr(item, "t_s", None)
            events.append(LoggedItem(len(t_l), host_t_s, t_item if t_item is not None else last_t, item))

    for kind, host_t_s, payload, end in _iter_chunks(path, is_rec, report):
        if kind == recording.HEADER and decoder is None and not header:
            try:
                header = json.loads(payload.decode("utf-8"))
                if not isinstance(header, dict):
                    raise ValueError("not an object")
            except (UnicodeDecodeError, ValueError) as exc:
                header, header_error = {}, f"unreadable recording header ({exc})"
        elif kind == recording.DATA:
            if decoder is None:
                decoder = decoder_for(dialect or header.get("dialect") or None)
            take(decoder.feed(payload, host_t_s), host_t_s)
        elif kind == recording.MARK:
            try:
                info = json.loads(payload.decode("utf-8"))
            except (UnicodeDecodeError, ValueError):
                info = {"mark": payload[:80].decode("utf-8", "replace")}
            events.append(LoggedItem(len(t_l), host_t_s, last_t, info if isinstance(info, dict) else {"mark": info}))
        intact_end = end
        task.advance(end - done)
        done = end
    if decoder is not None and hasattr(decoder, "flush"):
        take(decoder.flush(), None)
    task.done()

    n = len(t_l)
    raw: dict[str, np.ndarray] = {k: np.array(vec_l[k], dtype=float).reshape(n, 3) for k in VECTORS}
    present = {k: np.array(has_l[k], dtype=bool).reshape(n) for k in VECTORS}
    for k in SCALARS:
        raw[k] = np.array(sca_l[k], dtype=float).reshape(n)
    if calibration is None:
        calibration = ExportCalibration()
        if isinstance(header.get("calibration"), Mapping):
            try:
                calibration = calibration_from_json(header["calibration"], "header")
            except ValueError as exc:
                header_error = f"recording header calibration ignored: {exc}"
    cal = calibration.apply({k: raw[k] for k in VECTORS})
    return Session(
        path=path, header=header, is_recording=is_rec,
        dialect=getattr(decoder, "dialect", None) if decoder is not None else header.get("dialect"),
        board=board, t_s=np.array(t_l, dtype=float), host_t_s=np.array(host_l, dtype=float), raw=raw,
        present=present, cal=cal, calibration=calibration, events=events,
        board_quat_wxyz=np.array(quat_l, dtype=float).reshape(n, 4), file_bytes=size, intact_end=intact_end,
        report=report[0] if report else None, decode_errors=errors, header_error=header_error)


# ----------------------------------------------------------------------------------------------- fusion

SENSORS_NEEDED: dict[str, tuple[str, ...]] = {
    "altitude": ("pressure_pa",), "tilt": ("accel_g",), "compass2d": ("mag_ut",), "gyro": ("gyro_dps",),
    "ecompass": ("accel_g", "mag_ut"), "kalman6": ("accel_g", "gyro_dps"),
    "kalman9": ("accel_g", "gyro_dps", "mag_ut"),
    "vqf": ("accel_g", "gyro_dps", "mag_ut"), "vqf6d": ("accel_g", "gyro_dps"),
    "fusion": ("accel_g", "gyro_dps", "mag_ut"), "fusion6d": ("accel_g", "gyro_dps"),
}
"""What each estimator reads; an algorithm is usable on a session that has all of them."""


def usable_algorithms(session: Session) -> tuple[str, ...]:
    """The studio algorithms whose sensors the session carries (in the studio's order)."""
    from studio.fusion import ALGORITHMS

    have = {k for k in VECTORS if session.present[k].any()}
    if np.isfinite(session.raw["pressure_pa"]).any():
        have.add("pressure_pa")
    return tuple(a for a in ALGORITHMS if set(SENSORS_NEEDED.get(a, ("?",))) <= have)


def best_algorithm(session: Session) -> str:
    """The most complete orientation estimator the session's sensors allow (kalman9 first)."""
    usable = usable_algorithms(session)
    for name in ("kalman9", "kalman6", "ecompass", "tilt", "gyro", "compass2d"):
        if name in usable:
            return name
    return "kalman9"


def fuse(session: Session, algorithm: str, frame: str):
    """(BatchResult, estimator) of one algorithm over the session's calibrated readings."""
    from studio.fusion import make_estimator

    est = make_estimator(algorithm, frame)
    t, acc, gyr, mag, pres, temp = session.fusion_inputs()
    return est.update_batch(t, acc, gyr, mag, pres, temp), est
