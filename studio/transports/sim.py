"""sim:// — the simulated board as a transport, speaking any dialect at its own pace.

Query options: profile (see studio.simulator.PROFILES, default tumble), seed (default 0),
rate (Hz, default 100), dialect (native, nxp or motioncal; default native), speed (1 = real
time, a number = that many times real time, max = as fast as read() is called), and for a second
board on the same rig: mount=YAW,PITCH,ROLL (degrees: this board turned about its z, then y, then
x axis relative to the rig) and noise_seed=N (its own sensor noise). start=T (host monotonic
seconds) pins the simulator's clock, so boards opened at different moments in one process still
move as one rig. fusion=nxp_v7 (dialect=nxp): the board fuses with NXP V7.20's own algorithm instead of
the studio's filter for its NXP code (a board whose firmware is NXP's library).
"""

from __future__ import annotations

import collections
import importlib
import threading
import time

from studio.rotations import quat_from_axis_angle, quat_mul, quat_normalise
from studio.simulator.board import PROFILES, BoardParams, SimBoard, sim_board_id
from studio.transports import split_url
from studio.transports.base import TransportClosed, TransportError, TransportInfo

EMULATORS: dict[str, str] = {
    "native": "studio.simulator.emulate_native:NativeEmulator",
    "nxp": "studio.simulator.emulate_nxp:NxpEmulator",
    "motioncal": "studio.simulator.emulate_motioncal:MotionCalEmulator",
}

HELLO_PERIOD_S = 1.0
"""Boards re-announce themselves so that a reader attaching late learns the scales within 1 s."""


def make_emulator(dialect: str):
    try:
        target = EMULATORS[dialect]
    except KeyError:
        raise TransportError(f"sim:// cannot speak {dialect!r}; choose one of {', '.join(EMULATORS)}") from None
    module_name, _, class_name = target.partition(":")
    return getattr(importlib.import_module(module_name), class_name)()


def _nxp_board(dialect: str, fusion: str):
    """The NXP emulator with the board fusion `fusion` (studio or nxp_v7)."""
    from studio.simulator.emulate_nxp import NxpBoardParams, NxpEmulator

    if dialect != "nxp":
        raise TransportError("sim://: fusion= is the NXP board's (dialect=nxp)")
    try:
        return NxpEmulator(NxpBoardParams(fusion=fusion))
    except ValueError as exc:
        raise TransportError(f"sim://: {exc}") from None


def mount_quat(yaw_deg: float, pitch_deg: float, roll_deg: float) -> tuple[float, float, float, float]:
    """The mounting rotation: about z by yaw, then the new y by pitch, then the new x by roll (degrees)."""
    q = quat_mul(quat_from_axis_angle((0, 0, 1), yaw_deg), quat_from_axis_angle((0, 1, 0), pitch_deg))
    return quat_normalise(quat_mul(q, quat_from_axis_angle((1, 0, 0), roll_deg)))


def _number(query: dict[str, str], key: str, default: float, cast=float):
    if key not in query:
        return default
    try:
        return cast(query[key])
    except ValueError:
        raise TransportError(f"sim://: {key}={query[key]!r} is not a number") from None


def sim_link_extra(url: str) -> dict | None:
    """What a `sim://` link tells `BoardInfo.identity` (its `TransportInfo.extra`), from the URL alone;
    None for a URL the simulator refuses."""
    _, query = split_url(url)
    try:
        return {"sim_name": query.get("name", "SimBoard"), "sim_profile": query.get("profile", "tumble"),
                "sim_seed": _number(query, "seed", 0, int), "sim_noise_seed": _number(query, "noise_seed", None, int)}
    except TransportError:
        return None


CATCH_UP_SAMPLES = 64
"""Most readings one read generates (default 64, 0.64 s of a 100 Hz board); the rest follow in the next reads."""


class SimTransport:
    """Generates the board's bytes on demand; `board` exposes the simulator (and its truth)."""

    def __init__(self, url: str = "sim://") -> None:
        _, query = split_url(url)
        profile = query.get("profile", "tumble")
        if profile not in PROFILES:
            raise TransportError(f"sim://: unknown profile {profile!r}; choose one of {', '.join(PROFILES)}")
        speed_text = query.get("speed", "1")
        self.speed: float | None = None if speed_text == "max" else _number(query, "speed", 1.0)
        if self.speed is not None and self.speed <= 0:
            raise TransportError("sim://: speed must be positive or 'max'")
        mount = (1.0, 0.0, 0.0, 0.0)
        if "mount" in query:
            try:
                yaw, pitch, roll = (float(v) for v in query["mount"].split(","))
            except ValueError:
                raise TransportError("sim://: mount must be YAW,PITCH,ROLL in degrees, e.g. mount=30,0,5") from None
            mount = mount_quat(yaw, pitch, roll)
        try:
            params = BoardParams(profile=profile, seed=_number(query, "seed", 0, int),
                                 rate_hz=_number(query, "rate", 100.0), mount_wxyz=mount,
                                 noise_seed=_number(query, "noise_seed", None, int),
                                 name=query.get("name", "SimBoard"))
            self.board = SimBoard(params)
        except ValueError as exc:
            raise TransportError(f"sim://: {exc}") from None
        self.dialect = query.get("dialect", "native")
        self.emulator = make_emulator(self.dialect)
        if "fusion" in query:  # an NXP board whose firmware runs NXP's library (fusion=nxp_v7)
            self.emulator = _nxp_board(self.dialect, query["fusion"])
        if self.dialect == "native":
            self.emulator.board_id = sim_board_id(params)
        self.dialect_hint: str | None = self.dialect
        # The board's identity for its calibrations (studio.samples.BoardInfo.identity): NXP and MotionCal
        # streams cannot say which simulated board they come from, the link can.
        self.info = TransportInfo(url=url, kind="sim", description=f"Simulated board ({profile}, {self.dialect})",
                                  extra=sim_link_extra(url) or {})
        self._lock = threading.Lock()
        self._pending = bytearray()
        self._closed = False
        self._start_host_s: float | None = _number(query, "start", None) if "start" in query else None
        self._sent = 0
        self._last_hello_board_s = -HELLO_PERIOD_S
        self.readings_sent = 0
        self.last_reading = None
        self.truth_history: collections.deque = collections.deque(maxlen=int(10 * self.board.params.rate_hz))
        """(host monotonic s, board-to-ENU truth quaternion) of the last 10 s of readings, for checking views."""

    def magnetic_calibration(self):
        """The magnetic calibration this board needs, from the iron it simulates (a MagCalibration)."""
        return self.board.magnetic_calibration()

    def _hello(self) -> bytes:
        return self.emulator.hello(self.board.params.name, self.board.params.rate_hz, self.board.sensor_params.scales)

    def _due_samples(self) -> int:
        if self.speed is None:
            return 1
        if self._start_host_s is None:
            self._start_host_s = time.monotonic()
        elapsed_board_s = (time.monotonic() - self._start_host_s) * self.speed
        return int(elapsed_board_s * self.board.params.rate_hz) + 1 - self._sent

    def _generate(self, n: int) -> None:
        for _ in range(max(0, n)):
            reading = self.board.step()
            if reading.t_s - self._last_hello_board_s >= HELLO_PERIOD_S:
                self._pending += self._hello()
                self._last_hello_board_s = reading.t_s
            self._pending += self.emulator.encode(reading)
            self.last_reading = reading
            self.truth_history.append((time.monotonic(), reading.truth_quat_wxyz))
            self._sent += 1
            self.readings_sent += 1

    def read(self, max_bytes: int = 4096, timeout_s: float = 0.1) -> bytes:
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                if self._closed:
                    raise TransportClosed("sim:// is closed")
                if not self._pending:
                    # a reader that fell behind catches up a slice at a time, so that no read stalls it
                    self._generate(min(self._due_samples(), CATCH_UP_SAMPLES))
                if self._pending:
                    out = bytes(self._pending[:max_bytes])
                    del self._pending[:max_bytes]
                    return out
            now = time.monotonic()
            if now >= deadline:
                return b""
            time.sleep(min(deadline - now, 0.5 / self.board.params.rate_hz))

    def write(self, data: bytes) -> None:
        with self._lock:
            if self._closed:
                raise TransportClosed("sim:// is closed")
            self._pending += self.emulator.on_host_bytes(bytes(data))

    def close(self) -> None:
        with self._lock:
            self._closed = True
