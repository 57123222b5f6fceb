"""A decoder that sniffs the dialect from the stream's first bytes, then hands everything to that dialect's decoder.

It buffers until `firmware_protocol.detect.Detector` decides (at most 2 kB or 1 s of host time),
creates the chosen decoder with `make_decoder` and replays the buffered bytes through it, so no
byte is lost. A window of noise yields one `undetected` error and detection starts over on the
next bytes.
"""

from __future__ import annotations

from typing import Any

from firmware_protocol.detect import DetectParams, Detection, Detector
from firmware_protocol.errors import DecodeError
from studio.dialects.base import DecodedItem


def _make(dialect: str, options: dict[str, Any]):
    """make_decoder with only the options that dialect's decoder accepts (e.g. rate_hz is MotionCal's)."""
    from studio.dialects import make_decoder  # late: avoids an import cycle with the package

    return make_decoder(dialect, ignore_unknown=True, **options)


class AutoDecoder:
    """Auto-detecting decoder; `.chosen` is the Detection once made (None before)."""

    dialect = "auto"

    def __init__(self, params: DetectParams = DetectParams(), **options: Any) -> None:
        self.params = params
        self.options = options
        self.chosen: Detection | None = None
        self.delegate = None
        self._detector = Detector(params)
        self._pending = bytearray()
        self._pending_t: float | None = None
        self.bytes = 0
        self.errors = 0
        self.undetected_windows = 0
        self._unavailable = False

    def feed(self, chunk: bytes, host_t_s: float | None = None) -> list[DecodedItem]:
        self.bytes += len(chunk)
        if self.delegate is not None:
            return self.delegate.feed(chunk, host_t_s)
        if self._unavailable:
            return []
        if not self._pending:
            self._pending_t = host_t_s
        self._pending += chunk
        decision = self._detector.feed(chunk, host_t_s)
        if decision is None:
            return []
        return self._decided(decision)

    def flush(self) -> list[DecodedItem]:
        """End of stream: decide on what was seen, replay it, and flush the chosen decoder."""
        out: list[DecodedItem] = []
        if self.delegate is None and not self._unavailable and self._pending:
            out += self._decided(self._detector.finish())
        if self.delegate is not None and hasattr(self.delegate, "flush"):
            out += self.delegate.flush()
        return out

    def stats(self) -> dict[str, Any]:
        base: dict[str, Any] = {"bytes": self.bytes, "messages": 0, "errors": 0}
        if self.delegate is not None:
            base.update(self.delegate.stats())
        base["dialect"] = self.chosen.dialect if self.chosen is not None else None
        base["bytes"] = self.bytes
        base["errors"] = base.get("errors", 0) + self.errors
        if self.chosen is not None:
            base["detection"] = self.chosen.to_json()
        base["undetected_windows"] = self.undetected_windows
        return base

    def _decided(self, decision: Detection) -> list[DecodedItem]:
        if decision.dialect is None:
            self.undetected_windows += 1
            self.errors += 1
            err = DecodeError("undetected", f"{decision.reason}; still listening", None)
            self._pending.clear()
            self._detector = Detector(self.params)
            return [err]
        self.chosen = decision
        try:
            self.delegate = _make(decision.dialect, self.options)
        except ImportError as exc:
            self._unavailable = True
            self.errors += 1
            self._pending.clear()
            return [DecodeError("unsupported", f"detected the {decision.dialect} dialect, but its decoder is not "
                                f"available in this build ({exc})", None)]
        data = bytes(self._pending)
        self._pending.clear()
        return self.delegate.feed(data, self._pending_t)
