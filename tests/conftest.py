"""Shared fixtures: free ports, headless Chromium (Debian's, via playwright), artifact folder."""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = os.environ.get("STUDIO_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--enable-unsafe-swiftshader",
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def port() -> int:
    return free_port()


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


BROWSER_WAIT_MS = 90_000
"""How long a browser test's click or wait may take when it names no time of its own, ms."""


@pytest.fixture(scope="session")
def browser_context():
    """One headless Chromium for the session; tests open their own pages."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (apt-get install -y chromium)")
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="studio-chromium-")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_FLAGS,
            viewport={"width": 800, "height": 500},
        )
        # a page drawn in software WebGL beside other work takes 20-50 s to open at load 13-20: playwright's
        # own 30 s default for a click or a wait is a tight timeout there, so every one gets 90 s
        ctx.set_default_timeout(BROWSER_WAIT_MS)
        try:
            yield ctx
        finally:
            ctx.close()
            shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="session")
def tyrex_walk(tmp_path_factory):
    """`tyrex_walk(name)`: (the folder holding it, its arrays) of one tyrex phone walk, unpacked once per session
    from ../shared/data/tyrex. The data is part of the repository's environment: missing, the test fails."""
    from benchmarks import tyrex

    archive = tyrex.DEFAULT_DATA / "tyrex_nexus5.tar.xz"
    folders: dict[str, Path] = {}

    def walk(name: str) -> tuple[Path, dict]:
        if not archive.exists():
            pytest.fail(f"{archive} is missing: the tyrex phone walks (../shared/data/tyrex) belong to the environment")
        if name not in folders:
            folders[name] = tyrex.extract_sequence(archive, name, tmp_path_factory.mktemp("tyrex"))
        return folders[name], tyrex.load_sequence(folders[name], name)

    return walk


@pytest.fixture
def page(browser_context):
    page = browser_context.new_page()
    yield page
    page.close()


def pytest_sessionstart(session) -> None:
    """Compiles the fusion's numba kernels (or loads them from numba's on-disk cache) before any test runs.

    On a fresh clone the first pipeline compiles NXP V7's kernels, which takes from seconds to minutes on a
    loaded machine; without this, that time lands inside whichever test starts a pipeline first and eats its
    wait. A simulated board runs until NXP's Q9 (the last of them to answer) has a pose; subprocesses that
    start `studio run` later load the same cache.
    """
    import time

    from studio.device import Device
    from studio.pipeline import Pipeline

    pipe = Pipeline(opener=lambda u, d: Device.open(u, d))
    pipe.start("sim://?speed=4")
    try:
        deadline = time.monotonic() + 900
        while time.monotonic() < deadline:
            snap = pipe.snapshot()
            if snap.orientations.get("Q9") is not None and snap.samples_total > 400:
                break
            time.sleep(0.2)
    finally:
        pipe.stop()
