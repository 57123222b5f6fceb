"""The simulated board's native-protocol firmware: readings to frames, and answers to the studio's commands.

It behaves as the README's example firmware does:
- `hello()` frames the board's Hello (scales, rate, identity axes); the caller sends it at connect and
  about once a second (sim:// does), so a reader attaching late learns the scales. With
  `hello_interval_s` > 0, `encode()` repeats it by itself every that many board seconds instead;
- `encode(reading)` frames Pressure and Temperature when the reading has them, then RawImu (that order
  lets the studio merge them into one sample; b"" while the studio has stopped the stream);
- `on_host_bytes(data)` answers Commands and CalWrites: an Ack for each, and a CalEcho of what it stored
  (values read back as binary32, as a board would). SET_RATE_HZ is answered UNSUPPORTED: the
  simulator's rate is fixed by its URL.
"""

from __future__ import annotations

import math

from firmware_protocol.native import codec, spec
from firmware_protocol.native.packets import (
    Ack,
    CalEcho,
    CalWrite,
    Command,
    Hello,
    Pressure,
    RawImu,
    Temperature,
)
from firmware_protocol.native.parser import NativeParser
from studio.simulator.reading import SensorScales, SimReading

_IDENTITY9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
_OK, _UNSUPPORTED, _BAD_ARG = 0, 1, 2
_OP = {v.name: v.value for v in spec.ENUMS["CommandOp"]}


def _i16(v: int) -> int:
    return max(-32768, min(32767, int(v)))


def _i16x3(v: tuple[int, int, int]) -> tuple[int, int, int]:
    return (_i16(v[0]), _i16(v[1]), _i16(v[2]))


class NativeEmulator:
    """Native-protocol firmware of the simulated board (no I/O: bytes in, bytes out)."""

    dialect = "native"

    def __init__(
        self,
        board_id: int = 0x5F100001,
        firmware_version: str = "studio-sim 1.0",
        hello_interval_s: float = 0.0,
        pressure: bool = True,
        temperature: bool = True,
    ) -> None:
        """`hello_interval_s`: board seconds between Hellos repeated by encode() (0: the caller repeats them);
        `pressure`/`temperature`: whether the Hello announces those sensors."""
        self.board_id = board_id
        self.firmware_version = firmware_version
        self.hello_interval_us = int(hello_interval_s * 1e6)
        self.sensor_bits = 0x07 | (0x08 if pressure else 0) | (0x10 if temperature else 0)
        self.streaming = True
        self.calibrations: dict[int, CalEcho] = {s: CalEcho(0, s, (0.0, 0.0, 0.0), _IDENTITY9, 0.0, 0) for s in (0, 1, 2)}
        """Stored calibrations by CalSensor value, as the board would read them back."""
        self._parser = NativeParser()
        self._hello: Hello | None = None
        self._last_hello_us: int | None = None

    def hello(self, board_name: str, rate_hz: float, scales: SensorScales) -> bytes:
        """The Hello frame; also remembered for SEND_HELLO and the periodic repeat."""
        self._hello = Hello(
            protocol_version=spec.PROTOCOL_VERSION,
            schema_hash=spec.schema_hash(),
            board_id=self.board_id,
            board_name=board_name,
            firmware_version=self.firmware_version,
            sensors=self.sensor_bits,
            sample_rate_hz=float(rate_hz),
            accel_counts_per_g=scales.accel_counts_per_g,
            gyro_counts_per_dps=scales.gyro_counts_per_dps,
            mag_counts_per_ut=scales.mag_counts_per_ut,
            pressure_counts_per_pa=scales.pressure_counts_per_pa,
            temperature_counts_per_c=scales.temperature_counts_per_c,
        )
        return codec.encode(self._hello)

    def encode(self, reading: SimReading) -> bytes:
        """Frames for one reading: Pressure/Temperature when present, then RawImu (b"" while stopped)."""
        out = b""
        if self._hello is not None and self.hello_interval_us > 0:
            if self._last_hello_us is None or reading.t_us - self._last_hello_us >= self.hello_interval_us:
                if self._last_hello_us is not None:
                    out += codec.encode(self._hello)
                self._last_hello_us = reading.t_us
        if not self.streaming:
            return out
        seq = reading.seq & 0xFFFF
        t_us = reading.t_us & 0xFFFFFFFF
        # Pressure and Temperature go first, so that the studio merges them into this RawImu's sample.
        if reading.pressure_counts is not None:
            p = max(-(2**31), min(2**31 - 1, int(reading.pressure_counts)))
            out += codec.encode(Pressure(seq, t_us, p))
        if reading.temperature_counts is not None:
            out += codec.encode(Temperature(seq, t_us, _i16(reading.temperature_counts)))
        out += codec.encode(
            RawImu(seq, t_us, _i16x3(reading.accel_counts), _i16x3(reading.gyro_counts), _i16x3(reading.mag_counts))
        )
        return out

    def on_host_bytes(self, data: bytes) -> bytes:
        """The response frames to whatever `data` completes (Acks, CalEchos, Hello)."""
        out = b""
        for item in self._parser.feed(data):
            if isinstance(item, Command):
                out += self._on_command(item)
            elif isinstance(item, CalWrite):
                out += self._on_cal_write(item)
        return out

    def _ack(self, token: int, acked_id: int, op: int, status: int) -> bytes:
        return codec.encode(Ack(token, acked_id, op, status))

    def _echo(self, token: int, sensor: int) -> bytes:
        stored = self.calibrations[sensor]
        return codec.encode(CalEcho(token, sensor, stored.offset, stored.matrix, stored.magnitude, stored.flags))

    def _on_command(self, c: Command) -> bytes:
        op = c.op
        if op == _OP["PING"]:
            return self._ack(c.token, Command.ID, op, _OK)
        if op == _OP["SEND_HELLO"]:
            if self._hello is None:
                return self._ack(c.token, Command.ID, op, _UNSUPPORTED)
            return codec.encode(self._hello) + self._ack(c.token, Command.ID, op, _OK)
        if op in (_OP["START_STREAM"], _OP["STOP_STREAM"]):
            self.streaming = op == _OP["START_STREAM"]
            return self._ack(c.token, Command.ID, op, _OK)
        if op in (_OP["GET_CAL"], _OP["CLEAR_CAL"]):
            if c.arg not in self.calibrations:
                return self._ack(c.token, Command.ID, op, _BAD_ARG)
            if op == _OP["CLEAR_CAL"]:
                self.calibrations[c.arg] = CalEcho(0, c.arg, (0.0, 0.0, 0.0), _IDENTITY9, 0.0, 0)
            return self._ack(c.token, Command.ID, op, _OK) + self._echo(c.token, c.arg)
        return self._ack(c.token, Command.ID, op, _UNSUPPORTED)

    def _on_cal_write(self, w: CalWrite) -> bytes:
        values = w.offset + w.matrix + (w.magnitude,)
        if w.sensor not in self.calibrations or not all(math.isfinite(v) for v in values):
            return self._ack(w.token, CalWrite.ID, 0, _BAD_ARG)
        # Stored in RAM only: not persistent, and the simulated sensors do not apply it (flags 0).
        self.calibrations[w.sensor] = CalEcho(w.token, w.sensor, w.offset, w.matrix, w.magnitude, 0)
        return self._ack(w.token, CalWrite.ID, 0, _OK) + self._echo(w.token, w.sensor)
