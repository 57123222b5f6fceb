"""The samples of an offline command's input file, with the readings it needs, or a `StudioError` saying why not."""

from __future__ import annotations

from pathlib import Path

from studio.errors import StudioError


def load_samples_needing(path: str | Path, needed: tuple[str, ...]) -> list:
    """The `Sample`s of `path` (studio CSV or recording) when it has usable readings of every field in
    `needed` (e.g. ("mag_ut",)); `StudioError` naming the file when it is unreadable or lacks one."""
    from studio.sources import load_samples_or_reason, readings_problem

    samples, reason = load_samples_or_reason(path)
    if samples is None:
        raise StudioError(reason)
    problem = readings_problem(path, samples, needed)
    if problem:
        raise StudioError(problem)
    return samples
