"""An in-process studio on the simulator for browser tests: its pipeline, its app, its refresh thread."""

from __future__ import annotations

import threading
from pathlib import Path

from studio.device import Device
from studio.pipeline import Pipeline, PipelineParams


class InProcessStudio:
    """`StudioApp` over one simulated board; `cal_dir`, `recordings_dir` and `recording_opener` let a test
    make its files or its disk fail; `demo` serves the demo; `knows_iron` calibrates a simulated board
    from its own iron, as `studio run` does."""

    def __init__(self, port: int, tmp_path: Path, url: str = "sim://?seed=11", host: str = "127.0.0.1",
                 cal_dir: Path | None = None, recordings_dir: Path | None = None, recording_opener=None,
                 ports: list[str] | None = None, demo: bool = False, knows_iron: bool = False) -> None:
        from web.app import StudioApp

        self.url = url
        self.cal_dir = cal_dir or tmp_path / "cal"
        params = PipelineParams(calibration_dir=str(self.cal_dir),
                                recordings_dir=str(recordings_dir or tmp_path / "rec"),
                                simulator_knows_its_iron=knows_iron)
        kwargs = {"recording_opener": recording_opener} if recording_opener is not None else {}
        self.pipeline = Pipeline(params, opener=lambda u, d: Device.open(u, d), **kwargs)
        self.app = StudioApp(self.pipeline, host=host, port=port, demo=demo, list_ports=lambda: ports or [url])
        self.pipeline.start(url)
        self.thread = threading.Thread(target=self.app.serve, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.app.stop()
        self.thread.join(5)
        self.app.close()


def sigterm_seconds(proc, wait_s: float = 15.0) -> float:
    """Sends SIGTERM to the `studio` process `proc`; how long it took to exit, s (killed after `wait_s`)."""
    import signal
    import subprocess
    import time

    started = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return time.monotonic() - started
