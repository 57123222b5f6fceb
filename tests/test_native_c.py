"""The C encoder, compiled with the system `cc` and run: golden vectors, random differential frames, the README example.

No skip: a machine without a C compiler fails these tests, because firmware authors rely on the C side.
"""

from __future__ import annotations

import json
import random
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from firmware_protocol.native import gen
from firmware_protocol.native.codec import CODEC
from firmware_protocol.native.packets import RawImu

C_DIR = gen.ROOT / "c"
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wshadow", "-Werror", "-O1"]


def _cc() -> str:
    cc = shutil.which("cc")
    assert cc is not None, "a C compiler named `cc` must be on PATH to test the firmware encoder"
    return cc


@pytest.fixture(scope="module")
def test_sfp(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("sfp") / "test_sfp"
    proc = subprocess.run(
        [_cc(), *CFLAGS, f"-I{C_DIR}", str(C_DIR / "sfp.c"), str(C_DIR / "test_sfp.c"), "-o", str(exe)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    return exe


def test_c_reproduces_every_golden_vector(test_sfp):
    vectors = json.loads((gen.ROOT / "vectors" / "vectors.json").read_text(encoding="utf-8"))
    proc = subprocess.run([str(test_sfp)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    expected = (
        f"sfp: {len(vectors['crc16'])} crc, {len(vectors['cobs'])} cobs, "
        f"{len(vectors['packets'])} packet vectors passed"
    )
    assert expected in proc.stdout


def test_c_and_python_agree_on_random_raw_imu_frames(test_sfp):
    rng = random.Random(3)
    edges = [-32768, -32767, -256, -255, -1, 0, 1, 255, 256, 32767]
    packets = []
    for i in range(2000):
        pick = (lambda: rng.choice(edges)) if i % 3 == 0 else (lambda: rng.randint(-32768, 32767))
        packets.append(
            RawImu(
                rng.randint(0, 0xFFFF),
                rng.choice([0, 0xFFFFFFFF, rng.randint(0, 0xFFFFFFFF)]),
                (pick(), pick(), pick()),
                (pick(), pick(), pick()),
                (pick(), pick(), pick()),
            )
        )
    lines = "\n".join(
        " ".join(str(v) for v in (p.seq, p.t_us, *p.accel_counts, *p.gyro_counts, *p.mag_counts)) for p in packets
    )
    proc = subprocess.run([str(test_sfp), "rawimu"], input=lines + "\n", capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    got = proc.stdout.split()
    assert len(got) == len(packets)
    mismatches = [i for i, (p, h) in enumerate(zip(packets, got)) if CODEC.encode(p).hex() != h]
    assert mismatches == []


def test_the_readme_firmware_example_compiles(tmp_path):
    readme = (gen.ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(r"### Firmware main loop.*?```c\n(.*?)```", readme, re.S)
    assert match, "README.md lost its firmware example"
    src = tmp_path / "example.c"
    src.write_text(match.group(1), encoding="utf-8")
    proc = subprocess.run(
        [_cc(), *CFLAGS, f"-I{C_DIR}", "-c", str(src), "-o", str(tmp_path / "example.o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr


def test_generated_c_headers_are_fresh():
    stale = [p for p in gen.stale() if p.parent == C_DIR]
    assert stale == [], "run: python -m firmware_protocol gen"
