"""Counts what each tab uploads, part by part: an upload is bounded by the bytes that arrive, not the size it announces.

viser 1.1.1 buffers every part of an upload until the part count the page announced is reached, and
nothing ties the parts to the announced size: a page that announces 1,000 bytes in a million parts can
send 300 MiB. `UploadLedger` mirrors what viser keeps (each part index once, within the announced
count) and says when a tab sent more than it announced, so the gate drops the transfer and the
connection there. Each tab's transfers in flight together stay within the limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

MIN_PART_BYTES = 1024
"""The smallest part a page sends but the last (viser's client sends far larger ones): bounds the
announced part count, so a flood of tiny parts cannot outgrow the byte count in bookkeeping."""


@dataclass(frozen=True, slots=True)
class Refusal:
    """Why an upload is refused at its start."""

    too_large: bool
    """Over the limit (the page is told so); otherwise its part count does not fit its size."""
    reason: str


@dataclass(slots=True)
class _Transfer:
    announced_bytes: int
    announced_parts: int
    received_bytes: int = 0
    parts_seen: set[int] = field(default_factory=set)


class UploadLedger:
    """Per tab, the transfers in flight and the bytes each has received (no I/O, no threads)."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._transfers: dict[int, dict[str, _Transfer]] = {}

    def in_flight_bytes(self, client_id: int) -> int:
        """What this tab's unfinished transfers announced, bytes."""
        return sum(t.announced_bytes for t in self._transfers.get(client_id, {}).values())

    def start(self, client_id: int, transfer_id: str, size_bytes: int, part_count: int) -> Refusal | None:
        """Records a transfer; returns why it is refused (too large, or its part count does not fit its size)."""
        if size_bytes < 0 or not 0 <= part_count <= max(1, -(-size_bytes // MIN_PART_BYTES)) \
                or (size_bytes > 0) != (part_count > 0):
            return Refusal(False, f"{part_count} parts for {size_bytes} bytes")
        if size_bytes > self.max_bytes - self.in_flight_bytes(client_id):
            return Refusal(True, f"{size_bytes} bytes is over the limit of {self.max_bytes}")
        if part_count > 0:
            self._transfers.setdefault(client_id, {})[transfer_id] = _Transfer(size_bytes, part_count)
        return None

    def part(self, client_id: int, transfer_id: str, part_index: int, nbytes: int) -> str | None:
        """Counts one part; returns why the tab broke its announcement (then the transfer is forgotten).

        A part of a transfer not recorded here (finished, refused or never started) is no one's: viser
        keeps none of it either, and it is not counted.
        """
        transfers = self._transfers.get(client_id, {})
        t = transfers.get(transfer_id)
        if t is None:
            return None
        problem = None
        if not 0 <= part_index < t.announced_parts or part_index in t.parts_seen:
            problem = f"part {part_index} of {t.announced_parts} is out of range or repeated"
        elif t.received_bytes + nbytes > t.announced_bytes:
            problem = f"more than the {t.announced_bytes} bytes it announced arrived"
        if problem is not None:
            del transfers[transfer_id]
            return problem
        t.received_bytes += nbytes
        t.parts_seen.add(part_index)
        if len(t.parts_seen) == t.announced_parts:  # viser assembles it now
            del transfers[transfer_id]
        return None

    def forget(self, client_id: int) -> None:
        """The tab is gone (viser drops its buffered parts too)."""
        self._transfers.pop(client_id, None)
