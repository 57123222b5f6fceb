"""`studio record` reports the samples its file decodes to, also when the disk lags behind the board (issue 27, item 9)."""

from __future__ import annotations

import re
import time

from studio import recording
from studio.device import decode_file
from studio.samples import Sample
from tests.test_faults_cli import run


def _reported(err: str) -> tuple[int, int]:
    m = re.search(r"recorded (\d+) bytes \((\d+) samples\)", err)
    assert m, err
    return int(m.group(1)), int(m.group(2))


def _decoded(path) -> int:
    return sum(isinstance(item, Sample) for item in decode_file(path))


def test_the_reported_count_is_what_the_file_decodes_to(tmp_path, capsys):
    out = tmp_path / "quick.sfr"
    code, _, err = run(capsys, "record", "sim://?rate=200", "-o", out, "--duration", "1.0")
    assert code == 0
    _, samples = _reported(err)
    assert samples > 0 and samples == _decoded(out)


def test_a_slow_disk_does_not_change_the_count(tmp_path, capsys, monkeypatch):
    # Every chunk takes 20 ms to write: the writer's queue is still full when the pipeline stops, so the
    # live decoder's count and the file's part ways unless the file is counted after it is closed.
    slow = recording.RecordingWriter.write_data

    def write_data(self, host_t_s, chunk):
        time.sleep(0.02)
        slow(self, host_t_s, chunk)

    monkeypatch.setattr(recording.RecordingWriter, "write_data", write_data)
    out = tmp_path / "slow.sfr"
    code, _, err = run(capsys, "record", "sim://?rate=400", "-o", out, "--duration", "1.5")
    assert code == 0
    size, samples = _reported(err)
    assert samples > 0 and samples == _decoded(out)
    assert size == sum(len(r.payload) for r in recording.iter_records(out) if r.kind == recording.DATA)
