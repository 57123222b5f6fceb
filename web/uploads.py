"""Counts what each tab uploads, part by part: an upload is bounded by the bytes that arrive, not the size it announces.

viser 1.1.1 buffers every part of an upload until the part count the page announced is reached, and
nothing ties the parts to the announced size: a page that announces 1,000 bytes in a million parts can
send 300 MiB. `UploadLedger` holds every tab to its announcements: each part belongs to an announced
transfer, its index is new and within the announced count, and the bytes stay within the announced
size. The first part that breaks this (or a start whose part count cannot carry its size) is the
gate's cue to drop the transfer and the connection. An upload refused as too large is still counted,
though viser keeps none of it: the page goes on sending its parts (viser has no way to cancel), and
those must add up to what it announced too. Each tab's kept transfers together stay within the limit.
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
    kept: bool
    """viser buffers it (False: refused as too large, its parts are only counted)."""
    received_bytes: int = 0
    parts_seen: set[int] = field(default_factory=set)


class UploadLedger:
    """Per tab, the transfers in flight and the bytes each has received (no I/O, no threads)."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._transfers: dict[int, dict[str, _Transfer]] = {}

    def in_flight_bytes(self, client_id: int) -> int:
        """What this tab's unfinished kept transfers announced, bytes."""
        return sum(t.announced_bytes for t in self._transfers.get(client_id, {}).values() if t.kept)

    def start(self, client_id: int, transfer_id: str, size_bytes: int, part_count: int) -> Refusal | None:
        """Records a transfer; returns why it is refused: too large (its parts are then only counted), or
        malformed (its part count cannot carry its size, or it repeats a transfer in flight)."""
        transfers = self._transfers.setdefault(client_id, {})
        if size_bytes < 0 or not 0 <= part_count <= max(1, -(-size_bytes // MIN_PART_BYTES)) \
                or (size_bytes > 0) != (part_count > 0):
            return Refusal(False, f"{part_count} parts for {size_bytes} bytes")
        if transfer_id in transfers:
            return Refusal(False, "it restarts a transfer in flight")
        too_large = size_bytes > self.max_bytes - self.in_flight_bytes(client_id)
        if part_count > 0:
            transfers[transfer_id] = _Transfer(size_bytes, part_count, kept=not too_large)
        if too_large:
            return Refusal(True, f"{size_bytes} bytes is over the limit of {self.max_bytes}")
        return None

    def part(self, client_id: int, transfer_id: str, part_index: int, nbytes: int) -> str | None:
        """Counts one part; returns why the tab broke its announcements (then the transfer is forgotten)."""
        transfers = self._transfers.get(client_id, {})
        t = transfers.get(transfer_id)
        if t is None:
            return "a part of no upload in flight"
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
        if len(t.parts_seen) == t.announced_parts:  # viser assembles a kept one now
            del transfers[transfer_id]
        return None

    def forget(self, client_id: int) -> None:
        """The tab is gone (viser drops its buffered parts too)."""
        self._transfers.pop(client_id, None)
