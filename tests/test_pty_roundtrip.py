"""Every dialect through the simulator over a real pty and pyserial: detection, samples, commands, echoes."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from firmware_protocol import motioncal as mc
from firmware_protocol import nxp
from studio.device import Device
from studio.samples import BoardInfo, Event, Sample
from studio.simulator.pty_bridge import PtyBridge
from studio.transports.sim import SimTransport


class Bridged:
    """A simulated board served on a pty by a background pump, with the readings it encoded."""

    def __init__(self, tmp_path, url: str) -> None:
        self.sim = SimTransport(url)
        self.readings = []
        encode = self.sim.emulator.encode

        def spy(reading):
            self.readings.append(reading)
            return encode(reading)

        self.sim.emulator.encode = spy
        self.bridge = PtyBridge(self.sim, tmp_path / "ttySIM")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.bridge.pump(0.005)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.bridge.close()


def _collect(device: Device, until, timeout_s: float = 15.0) -> list:
    items: list = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        items += device.poll(0.05)
        if until(items):
            return items
    raise AssertionError(f"timed out; got {len(items)} items: {items[-5:]}")


def _samples(items) -> list[Sample]:
    return [i for i in items if isinstance(i, Sample)]


@pytest.fixture
def bridged(tmp_path):
    made = []

    def make(url):
        made.append(Bridged(tmp_path, url))
        return made[-1]

    yield make
    for b in made:
        b.close()


@pytest.mark.parametrize("dialect", ["native", "nxp", "motioncal"])
def test_auto_detection_and_samples_over_a_pty(bridged, dialect):
    board = bridged(f"sim://?seed=2&dialect={dialect}")
    device = Device.open(f"serial://{board.bridge.link}?baud=115200")  # dialect auto-detected
    try:
        items = _collect(device, lambda items: len(_samples(items)) >= 30)
        assert device.decoder.chosen.dialect == dialect
        samples = _samples(items)
        norms = [np.linalg.norm(s.accel_g) for s in samples if s.accel_g is not None]
        assert len(norms) >= 20 and 0.9 < np.median(norms) < 1.1
        assert device.stats()["errors"] == 0
    finally:
        device.close()


def test_native_samples_are_exactly_the_simulated_counts(bridged):
    board = bridged("sim://?seed=4&dialect=native")
    device = Device.open(f"serial://{board.bridge.link}", "native")
    try:
        items = _collect(device, lambda items: len(_samples(items)) >= 50)
    finally:
        device.close()
    by_seq = {r.seq % 65536: r for r in board.readings}
    for s in _samples(items)[:50]:
        r = by_seq[s.seq]
        assert s.accel_g == pytest.approx(r.accel_g, abs=1e-12)
        assert s.mag_ut == pytest.approx(r.mag_ut, abs=1e-12)
        assert s.gyro_dps == pytest.approx(r.gyro_dps, abs=1e-12)


def test_nxp_board_obeys_the_algorithm_command_over_a_pty(bridged):
    board = bridged("sim://?seed=5&dialect=nxp")
    device = Device.open(f"serial://{board.bridge.link}", "nxp")
    try:
        _collect(device, lambda items: any(isinstance(i, BoardInfo) for i in items))
        device.write(nxp.command_bytes("Q6AG"))
        items = _collect(device, lambda items: any(
            isinstance(i, BoardInfo) and "Q6AG" in str(i.extra.get("algorithm", "")) for i in items))
        assert any(isinstance(i, Event) and i.kind == "kalman" for i in _collect(
            device, lambda items: any(isinstance(i, Event) and i.kind == "kalman" for i in items)))
    finally:
        device.close()
    assert items


def test_motioncal_board_stores_a_calibration_and_the_echo_confirms_it(bridged):
    board = bridged("sim://?seed=6&dialect=motioncal")
    device = Device.open(f"serial://{board.bridge.link}", "motioncal")
    packet = mc.make_calibration_packet((12.5, -30.25, 41.0), ((1.02, 0.01, -0.02), (0.01, 0.98, 0.005),
                                                                (-0.02, 0.005, 1.0)), 47.5)
    packet = mc.round_like_echo(packet)
    try:
        _collect(device, lambda items: len(_samples(items)) >= 5)
        device.decoder.expect(packet)
        device.write(mc.encode_calibration_packet(packet))
        items = _collect(device, lambda items: any(isinstance(i, Event) and i.kind == "cal_confirmed" for i in items))
    finally:
        device.close()
    confirmed = next(i for i in items if isinstance(i, Event) and i.kind == "cal_confirmed")
    assert confirmed.fields["hard_iron_ut"] == pytest.approx([12.5, -30.25, 41.0], abs=1e-3)
    assert board.sim.emulator.received, "the board must have stored the packet"
