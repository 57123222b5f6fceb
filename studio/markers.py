"""The user's markers of a recording, as values placed in time (and the note its header carries)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True, slots=True)
class Marker:
    """One marker a user added while recording."""

    number: int
    """1 for the first marker of the recording, 2 for the next, ..."""
    at_s: float
    """When it was added, s from the start of the recording's data (the replay timeline's origin)."""
    text: str


def marker_text(info: Mapping[str, Any]) -> str | None:
    """The text of a user's marker from a recording mark's JSON; None for the studio's own marks (link gaps)."""
    text = info.get("marker") if isinstance(info, Mapping) else None
    return None if text is None else str(text)


def recording_note(header: Mapping[str, Any]) -> str:
    """The note the recording was started with ("" when none)."""
    note = header.get("notes") if isinstance(header, Mapping) else None
    return str(note).strip() if note else ""
