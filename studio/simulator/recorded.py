"""A simulated board's session written as a studio recording, as the recorder would have stored its bytes.

Tests and benchmarks need recordings of known boards (still ones with a chosen noise, late or dropped
chunks); this writes the native protocol's hello and readings in USB-sized chunks with host times.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Collection

from studio.recording import RecordingWriter
from studio.simulator.board import SimBoard
from studio.simulator.emulate_native import NativeEmulator


def write_native_recording(path: str | Path, board: SimBoard, seconds: float, header: dict[str, Any] | None = None,
                           chunk_readings: int = 5, host_s: Callable[[float], float] = lambda board_s: board_s,
                           hello_host_s: float | None = None, dropped: Collection[int] = ()) -> Path:
    """Writes `seconds` of `board` to `path` in the native protocol and returns the path.

    header: keys added to the recording header (device "sim://?profile=<profile>", dialect "native").
    chunk_readings: readings per data record (a USB transfer's worth). host_s: the host time (s) at which
    a chunk whose last reading has board time t (s) arrived; the identity by default. hello_host_s: the
    host time of the hello (default host_s(0)). dropped: reading indices left out, as a lossy link would.
    """
    emulator = NativeEmulator()
    rate_hz = board.params.rate_hz
    writer = RecordingWriter(path, {"device": f"sim://?profile={board.params.profile}", "dialect": "native",
                                    **(header or {})})
    writer.write_data(host_s(0.0) if hello_host_s is None else hello_host_s,
                      emulator.hello(board.params.name, rate_hz, board.sensor_params.scales))
    chunk = b""
    board_s = 0.0
    for i in range(board.duration_samples(seconds)):
        r = board.step()
        board_s = r.t_us * 1e-6
        if i not in dropped:
            chunk += emulator.encode(r)
        if i % chunk_readings == chunk_readings - 1:
            writer.write_data(host_s(board_s), chunk)
            chunk = b""
    if chunk:
        writer.write_data(host_s(board_s), chunk)
    writer.close()
    return Path(path)
