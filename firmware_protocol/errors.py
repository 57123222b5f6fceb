"""Decode errors as values, shared by every dialect parser.

Parsers never raise on bad bytes. They return `DecodeError` values next to the messages they
decoded, and count them in their stats, so a damaged frame costs only itself.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class DecodeError:
    """One piece of input a parser could not turn into a message."""

    code: str
    """A stable short name: crc, cobs, oversize, truncated, length, unknown_type, garbage, syntax, ..."""
    detail: str
    """A plain-language sentence for people."""
    offset: int | None = None
    """Byte offset in the stream where the damaged piece started, when known."""

    def to_json(self) -> dict:
        return {"kind": "error", "code": self.code, "detail": self.detail, "offset": self.offset}
