"""Bad input refused before anything starts (issue 30, item 6): option values, outputs that exist, damaged magics."""

from __future__ import annotations

import json
import math
import re
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from studio import recording
from studio.cli import main
from tests.test_export_csv import make_recording
from tests.test_faults_cli import _commands, one_error_line, run, stats_of


@pytest.fixture(scope="module")
def clean_recording(tmp_path_factory) -> Path:
    return make_recording(tmp_path_factory.mktemp("bad-input") / "clean.sfr", reads=60, read_bytes=256)


# ------------------------------------------------------------------------------------ option values

@pytest.mark.parametrize("argv, option", [
    (["record", "sim://", "-o", "OUT", "--duration", "-1"], "--duration"),
    (["record", "sim://", "-o", "OUT", "--duration", "nan"], "--duration"),
    (["record", "sim://", "-o", "OUT", "--duration", "0"], "--duration"),
    (["decode", "sim://", "--duration", "-5"], "--duration"),
    (["decode", "sim://", "--duration", "nan"], "--duration"),
    (["decode", "sim://", "--duration", "inf"], "--duration"),
    (["decode", "sim://", "--limit", "-1"], "--limit"),
    (["decode", "sim://", "--limit", "two"], "--limit"),
    (["simulate", "--duration", "-3"], "--duration"),
])
def test_a_bad_number_is_refused_by_the_parser(tmp_path, capsys, argv, option):
    out = tmp_path / "out.sfr"
    with pytest.raises(SystemExit) as exit_:
        main([str(out) if a == "OUT" else a for a in argv])
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    last = err.strip().splitlines()[-1]
    assert f"error: argument {option}: must be" in last and repr(argv[-1]) in last, err
    assert not out.exists()  # nothing was started


def test_a_limit_of_0_is_a_stats_line_only(clean_recording, capsys):
    code, out, _ = run(capsys, "decode", clean_recording, "--limit", "0")
    assert code == 0 and len(out.splitlines()) == 1 and stats_of(out)["errors"] == 0


# ------------------------------------------------------------------------------------ existing outputs

@pytest.mark.parametrize("command", ["decode", "fuse", "export", "noise", "report", "magcal", "record"])
def test_an_existing_output_is_replaced_only_with_force(tmp_path, capsys, command):
    out = tmp_path / ("old.png" if command == "noise" else "old.out")
    out.write_text("keep me")
    commands = _commands(tmp_path / "missing.sfr", tmp_path / "missing.csv")
    argv = [str(out) if a == "OUT" else a for a in commands[command]]
    code, stdout, err = run(capsys, *argv)
    line = one_error_line(err)
    assert code == 2 and stdout == "" and str(out) in line and "--force" in line
    assert "missing." not in line and out.read_text() == "keep me"  # refused before the input was looked at
    code, _, err = run(capsys, *argv, "--force")
    assert "already exists" not in err  # past the check: now the missing input (or the command) speaks
    if command == "record":
        assert code == 0 and recording.is_recording(out)  # replaced by the new recording


@pytest.mark.parametrize("force", [False, True])
@pytest.mark.parametrize("damaged_magic", [False, True])
def test_a_recording_is_never_overwritten(clean_recording, tmp_path, capsys, force, damaged_magic):
    target = tmp_path / "session.sfr"
    data = bytearray(clean_recording.read_bytes())
    if damaged_magic:
        data[3] ^= 0x01
    target.write_bytes(bytes(data))
    extra = ["--force"] if force else []
    for argv in (["export", clean_recording, "--to", "csv", "-o", target],
                 ["export", clean_recording, "--to", "rrd", "-o", target],
                 ["decode", clean_recording, "-o", target]):
        code, stdout, err = run(capsys, *argv, *extra)
        line = one_error_line(err)
        assert code == 2 and "is a studio recording, and the studio never overwrites one" in line, argv
        assert target.read_bytes() == bytes(data)
    # `record` onto an existing recording: refused unless --force, which puts the new session in its place
    code, _, err = run(capsys, "record", "sim://", "-o", target, "--duration", "0.2", *extra)
    if force:
        assert code == 0 and recording.is_recording(target) and target.read_bytes() != bytes(data)
    else:
        line = one_error_line(err)
        assert code == 2 and "--force" in line and target.read_bytes() == bytes(data)


def test_devices_need_no_force(clean_recording, capsys):
    code, _, err = run(capsys, "export", clean_recording, "--to", "csv", "-o", "/dev/null")
    assert code == 0, err


# ------------------------------------------------------------------------------------ a damaged magic

@pytest.mark.parametrize("byte", range(len(recording.MAGIC)))
def test_a_flipped_magic_byte_is_damage_like_any_other(clean_recording, tmp_path, capsys, byte):
    _, out, _ = run(capsys, "decode", clean_recording)
    clean = stats_of(out)
    data = bytearray(clean_recording.read_bytes())
    data[byte] ^= 0x20
    flipped = tmp_path / "flipped.sfr"
    flipped.write_bytes(bytes(data))
    code, out, err = run(capsys, "decode", flipped)
    stats = stats_of(out)
    assert code == 0 and err == ""
    assert (stats["damaged_records"], stats["damaged_bytes"]) == (1, len(recording.MAGIC))
    assert stats["errors"] == clean["errors"] + 1 and stats["errors"] > 0
    # everything after the magic is read as before: the same samples
    assert stats["samples"] == clean["samples"] and stats["bytes"] == clean["bytes"]
    samples = [json.loads(line) for line in out.splitlines() if json.loads(line)["kind"] == "sample"]
    assert len(samples) == clean["samples"]


def test_a_whole_damaged_magic_is_known_by_the_header_record_after_it(clean_recording, tmp_path, capsys):
    data = bytearray(clean_recording.read_bytes())
    data[:len(recording.MAGIC)] = b"\x00" * len(recording.MAGIC)
    path = tmp_path / "zeroed.sfr"
    path.write_bytes(bytes(data))
    stats = stats_of(run(capsys, "decode", path)[1])
    assert (stats["damaged_records"], stats["damaged_bytes"]) == (1, len(recording.MAGIC))


@pytest.mark.parametrize("start", [b"", b"SFS", b"garbage!garbage!", b"\x00" * 64, b"SFSREC1\n"[:7]])
def test_other_starts_are_no_recording(start):
    assert not recording.looks_like_recording(start)


# ------------------------------------------------------------------------------------ replay: refused before serving

ROOT = Path(__file__).resolve().parent.parent


def _studio(*argv, timeout_s: float = 60.0) -> tuple[subprocess.CompletedProcess, float]:
    """`python -m studio ARGV` as a user runs it, and how long it took (s)."""
    start = time.monotonic()
    result = subprocess.run([sys.executable, "-m", "studio", *map(str, argv)], capture_output=True, text=True,
                            cwd=ROOT, timeout=timeout_s, env={**os.environ, "PYTHONPATH": str(ROOT)})
    return result, time.monotonic() - start


def _command(capsys, own_interpreter: bool, *argv) -> tuple[int, str, str, float]:
    """(exit code, stdout, stderr, seconds taken) of the command `argv`: in its own interpreter as a user runs
    it, or through the same `main` in this process (no interpreter start: 0.8 s quiet, seconds when busy)."""
    if own_interpreter:
        result, took_s = _studio(*argv)
        return result.returncode, result.stdout, result.stderr, took_s
    start = time.monotonic()
    code, out, err = run(capsys, *argv)
    return code, out, err, time.monotonic() - start


def _unplayable(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """(file, what the refusal says) of every kind of file a replay cannot show."""
    folder = tmp_path / "folder.sfr"
    folder.mkdir()
    empty = tmp_path / "empty.sfr"
    empty.write_bytes(b"")
    garbage = tmp_path / "garbage.sfr"
    garbage.write_bytes(np.random.default_rng(3).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    nan_doubles = tmp_path / "nan.sfr"
    nan_doubles.write_bytes(struct.pack("<d", math.nan) * 500)
    nan_text = tmp_path / "nan.csv"
    nan_text.write_text("t_s,accel_x_g,accel_y_g,accel_z_g\n" + "nan,nan,nan,nan\n" * 100)
    header_only = tmp_path / "header-only.sfr"
    recording.RecordingWriter(header_only, {"dialect": "native"}).close()
    nan_readings = tmp_path / "nan-readings.sfr"
    writer = recording.RecordingWriter(nan_readings, {"dialect": "motioncal"})
    for i in range(30):
        writer.write_data(i * 0.01, b"Uni:nan,nan,nan,nan,nan,nan,nan,nan,nan\r\n")
    writer.close()
    return {"folder": (folder, "is a folder"), "empty": (empty, "is empty"),
            "garbage": (garbage, "is not a studio recording"),
            "NaN doubles": (nan_doubles, "is not a studio recording"),
            "NaN text": (nan_text, "is not a studio recording"), "header only": (header_only, "holds no recorded data"),
            "NaN readings": (nan_readings, "decodes to no samples")}


def test_replay_refuses_what_it_cannot_show_before_serving(tmp_path, capsys):
    for i, (kind, (path, says)) in enumerate(_unplayable(tmp_path).items()):
        # --duration 30: were a server started, the command would run for 30 s and exit 0. The first kind as
        # a user runs it (its own interpreter); the others through the same `main` in this process
        code, out, err, took_s = _command(capsys, i == 0, "replay", path, "--no-browser", "--port", "0",
                                          "--duration", "30")
        assert code == 2, (kind, out, err)
        line = one_error_line(err)
        assert says in line and str(path) in line, (kind, line)
        assert "Studio running" not in out and took_s < 20, kind


def test_a_replay_of_only_non_finite_readings_is_refused(tmp_path, monkeypatch):
    import studio.device
    from studio.replay_check import replay_problem
    from studio.samples import Sample

    path = make_recording(tmp_path / "r.sfr", reads=20, read_bytes=256)
    assert replay_problem(path) is None

    class NanDecoder:  # a dialect whose numbers are floats could carry NaN: one that gives only those
        def feed(self, chunk, host_t_s):
            return [Sample(t_s=0.0, accel_g=(math.nan, 0.0, 1.0), gyro_dps=(math.inf, 0.0, 0.0))]

    monkeypatch.setattr(studio.device, "decoder_for", lambda *a, **k: NanDecoder())
    problem = replay_problem(path)
    assert problem is not None and "none of its 20 samples has a finite reading" in problem


def test_replay_of_a_good_recording_still_serves(clean_recording):
    result, _ = _studio("replay", clean_recording, "--no-browser", "--port", "0", "--duration", "1")
    assert result.returncode == 0 and "Studio running at http://127.0.0.1:" in result.stdout, result.stderr


# ------------------------------------------------------------------------------------ --host: refused within 5 s

@pytest.mark.parametrize("host, says", [
    ("999.1.1.1", "is not an IP address"),
    ("8.8.8.8", "not an address of this machine"),  # only bound to, which fails here: nothing is sent to it
    ("192.0.2.1", "not an address of this machine"),
    ("", "--host is empty"),
])
def test_run_refuses_a_host_it_cannot_serve_on_within_5_s(host, says, capsys):
    # one as a user runs it (its own interpreter), the others through the same `main` here
    code, out, err, took_s = _command(capsys, host == "999.1.1.1", "run", "--host", host, "--no-browser",
                                      "--port", "0", "--duration", "30")
    assert code == 2, (out, err)
    assert says in one_error_line(err) and took_s < 5.0 + 3.0  # 3 s: the interpreter start on a busy machine
    assert "Studio running" not in out


def test_a_host_that_does_not_resolve_is_refused(capsys, monkeypatch):
    import socket

    def no_such_name(*_args, **_kwargs):
        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")

    monkeypatch.setattr(socket, "getaddrinfo", no_such_name)  # no resolver is asked: nothing leaves the machine
    code, out, err = run(capsys, "run", "--host", "no-such-host.invalid", "--no-browser", "--port", "0")
    assert code == 2 and out == "" and "no such host name" in one_error_line(err)


def test_a_resolver_that_never_answers_is_refused_in_time(capsys, monkeypatch):
    import socket

    from studio import serve_host

    monkeypatch.setattr(socket, "getaddrinfo", lambda *a, **k: time.sleep(8) or [])  # answers only after 8 s
    start = time.monotonic()
    code, _, err = run(capsys, "run", "--host", "slow.example", "--no-browser", "--port", "0")
    took_s = time.monotonic() - start
    assert code == 2 and "did not resolve within" in one_error_line(err)
    assert serve_host.RESOLVE_TIMEOUT_S <= took_s < 5.0


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "0.0.0.0", " 127.0.0.1 "])
def test_hosts_of_this_machine_are_accepted(host):
    from studio.serve_host import host_problem

    assert host_problem(host) is None


# ------------------------------------------------------------------------------------ timestamps out of order

def _still_csv(path: Path, t_s: np.ndarray) -> Path:
    rng = np.random.default_rng(5)
    acc = rng.normal(0, 0.001, (len(t_s), 3)) + [0, 0, 1]
    gyr = rng.normal(0, 0.05, (len(t_s), 3))
    rows = ["t_s,accel_x_g,accel_y_g,accel_z_g,gyro_x_dps,gyro_y_dps,gyro_z_dps"]
    rows += [",".join(f"{v:.6f}" for v in (t, *a, *g)) for t, a, g in zip(t_s, acc, gyr)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.fixture()
def disordered_csv(tmp_path) -> Path:
    """30 s at 100 Hz with 2 steps back in time and 3 repeated timestamps."""
    t = np.arange(3000) / 100.0
    t[500] = t[499]                     # a repeat
    t[1000] = t[998]                    # a step back (1000 < 999) ...
    t[1001:1003] = t[1000]              # ... then 2 repeats of it
    t[2000] = t[1990]                   # another step back
    return _still_csv(tmp_path / "disordered.csv", t)


WARNING = re.compile(r"of 3000 timestamps, 2 go back in time and 3 repeat the one before")


@pytest.mark.parametrize("argv", [
    ["fuse", "IN", "-a", "tilt", "-o", "OUT.csv"],
    ["noise", "IN"],
    ["noise", "IN", "--json"],
    ["report", "IN", "-o", "OUT.html", "--no-plots"],
])
def test_timestamps_that_go_back_or_repeat_are_counted_and_said(disordered_csv, tmp_path, capsys, argv):
    argv = [disordered_csv if a == "IN" else tmp_path / a if a.startswith("OUT") else a for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    warnings = [line for line in err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and WARNING.search(warnings[0]) and str(disordered_csv) in warnings[0], err
    if "--json" in argv:
        timing = json.loads(out)["timing"]
        assert timing["input_time_order"] == {"backwards": 2, "repeated": 3}
        assert any(WARNING.search(note) for note in timing["notes"])
    if argv[0] == "report":
        assert WARNING.search((tmp_path / "OUT.html").read_text(encoding="utf-8"))


@pytest.mark.parametrize("argv", [["fuse", "IN", "-a", "tilt", "-o", "OUT.csv"], ["noise", "IN", "--json"]])
def test_timestamps_in_order_are_no_warning(tmp_path, capsys, argv):
    ordered = _still_csv(tmp_path / "ordered.csv", np.arange(3000) / 100.0)
    code, out, err = run(capsys, *[ordered if a == "IN" else tmp_path / a if a.startswith("OUT") else a for a in argv])
    assert code == 0 and "warning" not in err
    if "--json" in argv:
        assert json.loads(out)["timing"]["input_time_order"] == {"backwards": 0, "repeated": 0}


def test_time_order_counts_steps_in_arrival_order():
    from studio.analysis.timing import time_order

    order = time_order([0.0, 1.0, 1.0, 0.5, math.nan, 0.5, 2.0, 1.0])
    assert (order.samples, order.backwards, order.repeated) == (7, 2, 2)
    assert time_order([]).ordered and time_order([3.0]).ordered and time_order([1.0, math.nan, 2.0]).ordered


# ------------------------------------------------------------------------------------ a damaged replay on the page

def _replayed_to_the_end(path: Path):
    """The pipeline's snapshot once it has replayed `path` at full speed (what the page draws from), started
    waiting for a page as `studio replay` does (it then waits for Play too), which hears of the damage once it connects."""
    from studio.device import Device
    from studio.pipeline import Pipeline
    from tests.waiting import wait_until

    pipe = Pipeline(opener=lambda u, d: Device.open(u, d))
    pipe.start(f"replay://{path}?speed=max&hold=1&wait=page")
    try:
        assert wait_until(lambda: pipe.snapshot().replay is not None, 60)
        time.sleep(0.3)
        assert not any("damaged" in n.text for n in pipe.snapshot().notices)  # nobody watching yet
        pipe.page_connected()
        assert wait_until(lambda: (pipe.snapshot().replay or {}).get("at_end"), 60)
        return pipe.snapshot()
    finally:
        pipe.stop()


def test_a_damaged_replay_shows_its_container_damage(tmp_path, capsys):
    from tests.test_faults_cli import damage

    clean = make_recording(tmp_path / "clean.sfr", reads=200, read_bytes=256)
    damaged = tmp_path / "damaged.sfr"
    damaged.write_bytes(damage(clean.read_bytes(), seed=15))
    stats = stats_of(run(capsys, "decode", damaged)[1])
    assert stats["damaged_records"] > 0

    snap = _replayed_to_the_end(damaged)
    # the page's link line says errors N (the device's count), the status the errors total, a notice why
    assert snap.link["damaged_records"] == stats["damaged_records"]
    assert snap.link["damaged_bytes"] == stats["damaged_bytes"]
    assert snap.link["errors"] >= stats["damaged_records"] and snap.errors_total >= stats["damaged_records"]
    notices = [n.text for n in snap.notices if n.level == "warning"]
    assert any(f"{stats['damaged_records']} damaged stretches ({stats['damaged_bytes']} bytes)" in t for t in notices)

    snap = _replayed_to_the_end(clean)
    assert snap.link["damaged_records"] == 0 and not any("damaged" in n.text for n in snap.notices)
