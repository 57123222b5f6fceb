"""Dialect decoders: a wire parser plus the mapping of its messages to `Sample`s and events.

A decoder is fed raw chunks and returns `Sample`, `BoardInfo`, `Event` and `DecodeError` values
in physical units with unwrapped board time. `make_decoder(name)` picks one by dialect name.
"""

from __future__ import annotations

import importlib

from studio.dialects.base import Decoder as Decoder

DECODERS: dict[str, str] = {
    "native": "studio.dialects.native:NativeDecoder",
    "nxp": "studio.dialects.nxp:NxpDecoder",
    "motioncal": "studio.dialects.motioncal:MotionCalDecoder",
    "hid": "studio.dialects.hid:HidDecoder",
}


def make_decoder(dialect: str, **options) -> Decoder:
    """A fresh decoder for `dialect` (one of DECODERS); raises ValueError for an unknown name."""
    try:
        target = DECODERS[dialect]
    except KeyError:
        raise ValueError(f"unknown dialect {dialect!r}; choose one of {', '.join(DECODERS)}") from None
    module_name, _, class_name = target.partition(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    return cls(**options)
