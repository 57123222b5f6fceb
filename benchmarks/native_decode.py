"""Native protocol decode throughput in Python, against the line rate of a 1 Mbaud UART.

The stream is the simulator's native firmware output (RawImu + Pressure + Temperature, a Hello per
second, tumble motion, noisy counts), decoded in chunks as a serial reader would get them. Figures:
- deframe: bytes -> checked bodies (COBS + CRC);
- parse: bytes -> packet dataclasses (NativeParser);
- decode: bytes -> Samples in physical units (studio NativeDecoder, what the pipeline runs).
The line rate of 1 Mbaud 8N1 is 100 kB/s (10 bits per byte); the goal is parse >= 50x that (5 MB/s).
Medians of --runs interleaved runs, in bytes per CPU second of this process (wall clock alongside). Usage: python benchmarks/native_decode.py [--seconds 300] [--runs 7] [--chunk 4096]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from firmware_protocol.native.framing import Deframer  # noqa: E402
from firmware_protocol.native.parser import NativeParser  # noqa: E402
from studio.dialects.native import NativeDecoder  # noqa: E402
from studio.simulator.board import BoardParams, SimBoard  # noqa: E402
from studio.simulator.emulate_native import NativeEmulator  # noqa: E402

LINE_RATE_BPS = 1_000_000 / 10
"""Bytes per second of a 1 Mbaud 8N1 UART."""


def make_stream(seconds: float, rate_hz: float = 100.0) -> tuple[bytes, int]:
    board = SimBoard(BoardParams(profile="tumble", seed=1, rate_hz=rate_hz))
    emulator = NativeEmulator()
    parts = []
    n = int(seconds * rate_hz)
    for i, reading in enumerate(board.readings(n)):
        if i % int(rate_hz) == 0:
            parts.append(emulator.hello(board.params.name, rate_hz, board.sensor_params.scales))
        parts.append(emulator.encode(reading))
    return b"".join(parts), n


def run(make, stream: bytes, chunk: int) -> tuple[float, float]:
    """(bytes per CPU second of this process, bytes per wall-clock second)."""
    sink = make()
    feed = sink.feed
    c0, w0 = time.process_time(), time.perf_counter()
    for i in range(0, len(stream), chunk):
        feed(stream[i : i + chunk])
    return len(stream) / (time.process_time() - c0), len(stream) / (time.perf_counter() - w0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=300.0, help="simulated seconds of stream at 100 Hz")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--chunk", type=int, default=4096, help="bytes per feed() call")
    args = ap.parse_args()

    stream, readings = make_stream(args.seconds)
    check = NativeDecoder()
    check.feed(stream)
    stats = check.stats()
    assert stats["errors"] == 0 and stats["samples"] == readings, stats
    print(f"stream: {len(stream) / 1e6:.2f} MB, {stats['frames']} frames ({readings} RawImu + Pressure/Temperature/Hello), "
          f"chunks of {args.chunk} B, median of {args.runs} runs")
    makers = {"deframe": Deframer, "parse": NativeParser, "decode": NativeDecoder}
    cpu: dict[str, list[float]] = {name: [] for name in makers}
    wall: dict[str, list[float]] = {name: [] for name in makers}
    for _ in range(args.runs):  # interleaved, so that load from other processes hits all three alike
        for name, make in makers.items():
            c, w = run(make, stream, args.chunk)
            cpu[name].append(c)
            wall[name].append(w)
    # CPU time of this process is the decoder's own cost; wall clock also counts other processes on a
    # shared machine, so both are printed.
    figures = {name: statistics.median(r) for name, r in cpu.items()}
    print(f"line rate 1 Mbaud 8N1: {LINE_RATE_BPS / 1e6:.3f} MB/s")
    for name, rate in figures.items():
        w = statistics.median(wall[name])
        print(f"{name:8s} {rate / 1e6:6.2f} MB/s per CPU second = {rate / LINE_RATE_BPS:6.1f}x line rate"
              f"   (wall clock {w / 1e6:6.2f} MB/s = {w / LINE_RATE_BPS:6.1f}x)")
    ok = figures["parse"] >= 50 * LINE_RATE_BPS
    print(f"goal parse >= 50x line rate (5 MB/s): {'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
