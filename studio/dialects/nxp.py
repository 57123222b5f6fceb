"""NXP Sensor Fusion Toolbox stream → Samples, BoardInfo and events (angles, altitude, mag_cal, kalman, ...).

Type 1 becomes a `Sample` (board µs timestamp unwrapped into `t_s`, `seq` = packet number, the board's
own quaternion normalised into `quat_wxyz`); flags, board byte and the debug packet's build number
become a `BoardInfo`, emitted whenever any of them changes. Type 6's multiplexed variables are
collected into one `mag_cal` event each time IDs 0–3 have all been seen since the last one.
"""

from __future__ import annotations

import math
from typing import Any

from firmware_protocol import nxp
from firmware_protocol.errors import DecodeError
from studio.dialects.base import BoardClock, DecodedItem, SeqCounter
from studio.samples import BoardInfo, Event, Sample


def _normalised(q: tuple[float, float, float, float]) -> tuple[float, float, float, float] | None:
    n = math.sqrt(sum(c * c for c in q))
    if n < 1e-3:  # the NXP renormalisation guard: no usable orientation
        return None
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _l(v) -> list[float]:
    return [float(c) for c in v]


class NxpDecoder:
    """Decoder for the NXP Toolbox protocol (V4.22 and V7 layouts, told apart by length and build).

    The sensor vectors are, by default, exactly what the packet says (the frame's device axes and
    accelerometer sign, see `nxp.board_from_device`). Options for the device layer:
    - `board_axes=True` converts them to the studio's board axes with specific force, using the
      frame from the flags byte;
    - `blank_unused=True` turns a sensor the selected algorithm does not use, and that the board
      therefore sent as exactly (0, 0, 0), into None.
    """

    dialect = "nxp"

    def __init__(self, board_axes: bool = False, blank_unused: bool = False) -> None:
        self.board_axes = board_axes
        self.blank_unused = blank_unused
        self.parser = nxp.Parser()
        self.clock = BoardClock(tick_s=1e-6, wrap_bits=32)
        self.seq = SeqCounter(wrap_bits=8)
        self.bytes = 0
        self.messages = 0
        self.errors = 0
        self.mag_reserved = 0
        self.mag_cal_count = 0
        self._t_s: float | None = None
        self._board_byte: int | None = None
        self._flags: int | None = None
        self._build: int | None = None
        self._layout: str | None = None
        self._info_key: tuple | None = None
        self._mag: dict[int, tuple[int, int, int]] = {}
        self._mag_seen: set[int] = set()

    # ------------------------------------------------------------------------------------------
    def feed(self, chunk: bytes, host_t_s: float | None = None) -> list[DecodedItem]:
        self.bytes += len(chunk)
        out: list[DecodedItem] = []
        for msg in self.parser.feed(chunk):
            if isinstance(msg, DecodeError):
                self.errors += 1
                out.append(msg)
                continue
            self.messages += 1
            self.seq.update(msg.packet_number)
            handler = _HANDLERS[type(msg)]
            handler(self, msg, host_t_s, out)
        return out

    def flush(self) -> list[DecodedItem]:
        """End of stream: an unfinished packet is reported as truncated."""
        if self.parser.deframer.pending:
            self.errors += 1
            return [DecodeError("truncated", f"stream ended inside an NXP packet ({self.parser.deframer.pending} "
                                "bytes)", None)]
        return []

    def stats(self) -> dict[str, Any]:
        return {
            "dialect": self.dialect, "bytes": self.bytes, "messages": self.messages, "errors": self.errors,
            "packets_by_type": {str(k): v for k, v in sorted(self.parser.by_type.items())},
            "seq_gaps": self.seq.seq_gaps, "clock_wraps": self.clock.wraps,
            "skipped_before_sync": self.parser.deframer.skipped_before_sync,
            "mag_cal": self.mag_cal_count, "generation": self.generation,
        }

    # ------------------------------------------------------------------------------------------
    @property
    def generation(self) -> str | None:
        """V4.22, V5 or V7: from the debug build number, else from a type 6/7 layout seen."""
        if self._build is not None:
            return nxp.generation_of_build(self._build)
        return self._layout

    def _time(self, timestamp_us: int) -> float:
        self._t_s = self.clock.unwrap(timestamp_us)
        return self._t_s

    def _board_info(self, out: list[DecodedItem]) -> None:
        gen = self.generation
        board = self._board_byte
        flags = self._flags
        algorithm = nxp.ALGORITHM_CODES.get(flags & 0x0F) if flags is not None else None
        frame = nxp.FRAME_CODES.get(flags & 0x30) if flags is not None else None
        board_id = shield_id = None
        name = ""
        shield = None
        if board is not None:
            if gen == "V4.22":
                board_id = board
                name = nxp.V4_BOARDS.get(board, f"NXP board {board}")
            else:
                board_id, shield_id = board & 0x1F, board >> 5
                name = nxp.V7_BOARDS.get(board_id, f"NXP board {board_id}")
                shield = nxp.SHIELDS.get(shield_id, f"shield {shield_id}")
        key = (board_id, shield_id, self._build, frame, algorithm, gen)
        if key == self._info_key:
            return
        self._info_key = key
        extra: dict[str, Any] = {"algorithm": algorithm,
                                 "algorithm_studio": nxp.STUDIO_ALGORITHMS.get(algorithm or ""),
                                 "shield": shield, "generation": gen}
        if flags is not None and algorithm is None:
            extra["algorithm_code"] = flags & 0x0F
        out.append(BoardInfo(
            dialect="nxp", name=name, board_id=board_id, shield_id=shield_id,
            firmware=f"{self._build / 100:.2f}" if self._build is not None else "",
            firmware_build=self._build, frame=frame, extra=extra,
            board_id_is_unique=False))  # the board byte names the model (every FRDM-K64F sends 5), not the unit

    # ------------------------------------------------------------------------------------------
    def _on_main(self, p: nxp.MainPacket, host_t_s: float | None, out: list[DecodedItem]) -> None:
        self._board_byte, self._flags = p.board_byte, p.flags
        self._board_info(out)
        accel, mag, gyro = p.accel_g, p.mag_ut, p.gyro_dps
        if self.board_axes and p.frame is not None:
            accel, mag, gyro = nxp.board_from_device(p.frame, accel, mag, gyro)
        if self.blank_unused and p.algorithm is not None:
            uses = {"Q3": "a", "Q3M": "m", "Q3G": "g", "Q6MA": "am", "Q6AG": "ag", "Q9": "amg"}[p.algorithm]
            accel = None if "a" not in uses and not any(p.accel_counts) else accel
            mag = None if "m" not in uses and not any(p.mag_counts) else mag
            gyro = None if "g" not in uses and not any(p.gyro_counts) else gyro
        out.append(Sample(t_s=self._time(p.timestamp_us), seq=p.packet_number, accel_g=accel, gyro_dps=gyro,
                          mag_ut=mag, quat_wxyz=_normalised(p.quat_wxyz), host_t_s=host_t_s))

    def _on_debug(self, p: nxp.DebugPacket, host_t_s, out) -> None:
        self._build = p.firmware_build
        self._board_info(out)
        out.append(Event("debug", self._t_s, {"firmware_build": p.firmware_build,
                                               "firmware_version": p.firmware_version, "systicks": p.systicks}))

    def _on_rate(self, p: nxp.AngularRatePacket, host_t_s, out) -> None:
        out.append(Event("angular_rate", self._time(p.timestamp_us), {"omega_dps": _l(p.omega_dps)}))

    def _on_angles(self, p: nxp.AnglesPacket, host_t_s, out) -> None:
        out.append(Event("angles", self._time(p.timestamp_us),
                         {"roll_deg": p.roll_deg, "pitch_deg": p.pitch_deg, "compass_deg": p.compass_deg}))

    def _on_altitude(self, p: nxp.AltitudePacket, host_t_s, out) -> None:
        out.append(Event("altitude", self._time(p.timestamp_us),
                         {"altitude_m": p.altitude_m, "temperature_c": p.temperature_c}))

    def _on_mag(self, p: nxp.MagPacket, host_t_s, out) -> None:
        if self._layout != p.layout:
            self._layout = p.layout
            if self._build is None:
                self._board_info(out)
        if p.is_buffer_entry:
            k, i, j = p.buffer_bin()  # type: ignore[misc]
            out.append(Event("mag_buffer", self._t_s, {
                "id": p.var_id, "index": k, "i": i, "j": j, "valid": p.bin_valid, "counts": list(p.values),
                "mag_ut": [c / 10 for c in p.values], "buffer_count": p.buffer_count, "layout": p.layout}))
            return
        if p.var_id > 3:
            self.mag_reserved += 1
            return
        self._mag[p.var_id] = p.values
        self._mag_seen.add(p.var_id)
        if self._mag_seen < {0, 1, 2, 3}:
            return
        self._mag_seen.clear()
        self.mag_cal_count += 1
        v0, v1, v2, v3 = (self._mag[i] for i in range(4))
        xy, xz, yz = (c / 1000 for c in v3)
        d = [c / 1000 for c in v2]
        field_ut = p.field_ut if p.layout == "V7" else v0[1] / 10
        out.append(Event("mag_cal", self._t_s, {
            "hard_iron_ut": [c / 10 for c in v1],
            "soft_iron_inv": [[d[0], xy, xz], [xy, d[1], yz], [xz, yz, d[2]]],
            "field_ut": field_ut, "fit_error_pct": p.fit_error_pct, "fit_error_saturated": p.fit_error_saturated,
            "inclination_deg": v0[2] / 10, "buffer_count": p.buffer_count, "layout": p.layout}))

    def _on_kalman(self, p, host_t_s, out) -> None:
        if self._layout is None:
            self._layout = p.layout
        if isinstance(p, nxp.KalmanV7Packet):
            fields = {"layout": "V7", "gravity_z_err": _l(p.gravity_z_err), "gravity_q_err": _l(p.gravity_q_err),
                      "geomag_z_err": _l(p.geomag_z_err), "geomag_q_err": _l(p.geomag_q_err),
                      "gyro_offset_dps": _l(p.gyro_offset_dps), "inclination_deg": p.inclination_deg,
                      "accel_global_g": _l(p.accel_global_g), "displacement_m": _l(p.displacement_m)}
        else:
            fields = {"layout": "V4.22", "orientation_error_deg": _l(p.orientation_error_deg),
                      "gyro_offset_dps": _l(p.gyro_offset_dps),
                      "gyro_offset_error_dps": _l(p.gyro_offset_error_dps)}
        out.append(Event("kalman", self._t_s, fields))

    def _on_accel_cal(self, p: nxp.AccelCalPacket, host_t_s, out) -> None:
        out.append(Event("accel_cal", self._t_s, {
            "location": p.location, "measured": p.measured,
            "stored_g": _l(p.stored_g) if p.stored_g is not None else None, "offset_g": _l(p.offset_g),
            "gain_inv": [_l(r) for r in p.inv_w], "flat_rotation": [_l(r) for r in p.r0]}))


_HANDLERS = {
    nxp.MainPacket: NxpDecoder._on_main, nxp.DebugPacket: NxpDecoder._on_debug,
    nxp.AngularRatePacket: NxpDecoder._on_rate, nxp.AnglesPacket: NxpDecoder._on_angles,
    nxp.AltitudePacket: NxpDecoder._on_altitude, nxp.MagPacket: NxpDecoder._on_mag,
    nxp.KalmanV7Packet: NxpDecoder._on_kalman, nxp.KalmanV4Packet: NxpDecoder._on_kalman,
    nxp.AccelCalPacket: NxpDecoder._on_accel_cal,
}
