"""MotionCal / Adafruit text stream → Samples (Raw:), uni events, cal_echo, angles and log events.

`Raw:` lines become `Sample`s at MotionCal's scales. The text has no time: `t_s` is None unless the
decoder is given the board's nominal rate, in which case line n is at n / rate_hz. `Uni:` lines are
`uni` events with the sample fields; with `uni_samples=True` (the device layer) they also become
Samples, but only while the stream has shown no `Raw:` line, so a board that prints both is read
once. `Cal1:`/`Cal2:` are `cal_echo` events; after `expect(packet)` they are checked against the
calibration sent, and a `cal_confirmed` event follows once both lines match.
"""

from __future__ import annotations

import math
from typing import Any

from firmware_protocol import motioncal as mc
from firmware_protocol.errors import DecodeError
from studio.dialects.base import DecodedItem
from studio.samples import BoardInfo, Event, Sample


def _l(v) -> list[float]:
    return [float(c) for c in v]


class MotionCalDecoder:
    """Decoder for MotionCal's Raw:/Uni:/Cal1:/Cal2: lines and Adafruit's Orientation:/Quaternion:/Calibration:."""

    dialect = "motioncal"

    def __init__(self, rate_hz: float | None = None, uni_samples: bool = False,
                 firmware: str = "nxpmotionsense", max_line_bytes: int = mc.MAX_LINE_BYTES) -> None:
        if rate_hz is not None and not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        if firmware not in mc.FIRMWARE_UNITS:
            raise ValueError(f"unknown firmware {firmware!r}; choose one of {', '.join(mc.FIRMWARE_UNITS)}")
        self.rate_hz = rate_hz
        self.uni_samples = uni_samples
        self.firmware = firmware
        self.parser = mc.LineParser(max_line_bytes)
        self.bytes = 0
        self.messages = 0
        self.errors = 0
        self.raw_lines = 0
        self.uni_lines = 0
        self.cal_echoes = 0
        self._n = 0
        self._t_s: float | None = None
        self._announced = False
        self.expected: mc.CalibrationPacket | None = None
        self._matched: set[str] = set()
        self.confirmed = False

    def expect(self, packet: mc.CalibrationPacket | None) -> None:
        """Check the next Cal1/Cal2 echoes against `packet` (what the studio just sent; None stops checking)."""
        self.expected = packet.as_float32() if packet is not None else None
        self._matched.clear()
        self.confirmed = False

    def feed(self, chunk: bytes, host_t_s: float | None = None) -> list[DecodedItem]:
        self.bytes += len(chunk)
        out: list[DecodedItem] = []
        for msg in self.parser.feed(chunk):
            self._handle(msg, host_t_s, out)
        return out

    def flush(self) -> list[DecodedItem]:
        """End of stream: a last line without terminator is decoded too."""
        out: list[DecodedItem] = []
        for msg in self.parser.feed(b"\r"):
            self._handle(msg, None, out)
        return out

    def stats(self) -> dict[str, Any]:
        return {"dialect": self.dialect, "bytes": self.bytes, "messages": self.messages, "errors": self.errors,
                "raw_lines": self.raw_lines, "uni_lines": self.uni_lines, "cal_echoes": self.cal_echoes,
                "calibration_confirmed": self.confirmed}

    # ------------------------------------------------------------------------------------------
    def _next_time(self) -> float | None:
        if self.rate_hz is None:
            return None
        self._t_s = self._n / self.rate_hz
        self._n += 1
        return self._t_s

    def _announce(self, out: list[DecodedItem]) -> None:
        if not self._announced:
            self._announced = True
            out.append(BoardInfo(dialect="motioncal", name="MotionCal-compatible board", rate_hz=self.rate_hz,
                                 sensors=("accel", "gyro", "mag"), extra={"firmware_family": self.firmware}))

    def _handle(self, msg, host_t_s: float | None, out: list[DecodedItem]) -> None:
        if isinstance(msg, DecodeError):
            self.errors += 1
            out.append(msg)
            return
        self.messages += 1
        if isinstance(msg, mc.RawLine):
            self._announce(out)
            self.raw_lines += 1
            out.append(Sample(t_s=self._next_time(), accel_g=msg.accel_g, gyro_dps=msg.gyro_dps, mag_ut=msg.mag_ut,
                              host_t_s=host_t_s))
        elif isinstance(msg, mc.UniLine):
            self._announce(out)
            self.uni_lines += 1
            use_as_sample = self.uni_samples and self.raw_lines == 0
            t_s = self._next_time() if use_as_sample else self._t_s
            sample = Sample(t_s=t_s, accel_g=msg.accel_g, gyro_dps=msg.gyro_dps, mag_ut=msg.mag_ut, host_t_s=host_t_s)
            fields = sample.to_json()
            del fields["kind"], fields["t_s"]
            out.append(Event("uni", t_s, fields))
            if use_as_sample:
                out.append(sample)
        elif isinstance(msg, mc.CalLine):
            self.cal_echoes += 1
            fields: dict[str, Any] = {"line": msg.line, "values": list(msg.values)}
            if self.expected is not None:
                ok = mc.echo_matches(self.expected, msg.line, msg.values)
                fields["matches"] = ok
                if ok:
                    self._matched.add(msg.line)
                else:
                    self._matched.discard(msg.line)
            out.append(Event("cal_echo", self._t_s, fields))
            if self.expected is not None and not self.confirmed and self._matched >= {"Cal1", "Cal2"}:
                self.confirmed = True
                out.append(Event("cal_confirmed", self._t_s, {
                    "hard_iron_ut": _l(self.expected.hard_iron_ut),
                    "soft_iron_inv": [_l(r) for r in self.expected.soft_iron_inv],
                    "field_ut": float(self.expected.field_ut)}))
        elif isinstance(msg, mc.QuaternionLine):
            n = math.sqrt(sum(c * c for c in msg.quat_wxyz))
            if n < 1e-3:
                self.errors += 1
                out.append(DecodeError("range", "Quaternion: line with zero norm", None))
                return
            q = tuple(c / n for c in msg.quat_wxyz)
            out.append(Sample(t_s=self._t_s, quat_wxyz=q, host_t_s=host_t_s))  # type: ignore[arg-type]
        elif isinstance(msg, mc.OrientationLine):
            out.append(Event("angles", self._t_s, {"roll_deg": msg.roll_deg, "pitch_deg": msg.pitch_deg,
                                                   "compass_deg": msg.heading_deg}))
        elif isinstance(msg, mc.CalibrationStatusLine):
            out.append(Event("calibration_status", self._t_s, {"system": msg.system, "gyro": msg.gyro,
                                                               "accel": msg.accel, "mag": msg.mag}))
        elif isinstance(msg, mc.TextLine):
            out.append(Event("log", self._t_s, {"text": msg.text}))
