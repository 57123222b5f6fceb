"""Dialect decoders: a wire parser plus the mapping of its messages to `Sample`s and events.

A decoder is fed raw chunks and returns `Sample`, `BoardInfo`, `Event` and `DecodeError` values
in physical units with unwrapped board time. `make_decoder(name)` picks one by dialect name.
"""

from __future__ import annotations

import importlib
import inspect

from studio.dialects.base import Decoder as Decoder

DECODERS: dict[str, str] = {
    "native": "studio.dialects.native:NativeDecoder",
    "nxp": "studio.dialects.nxp:NxpDecoder",
    "motioncal": "studio.dialects.motioncal:MotionCalDecoder",
    "hid": "studio.dialects.hid:HidDecoder",
}


def make_decoder(dialect: str, ignore_unknown: bool = False, **options) -> Decoder:
    """A fresh decoder for `dialect` (one of DECODERS); raises ValueError for an unknown name.

    With `ignore_unknown`, options that this dialect's decoder does not take are dropped, so one
    option set (e.g. the device layer's) can serve every dialect.
    """
    try:
        target = DECODERS[dialect]
    except KeyError:
        raise ValueError(f"unknown dialect {dialect!r}; choose one of {', '.join(DECODERS)}") from None
    module_name, _, class_name = target.partition(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    if ignore_unknown:
        accepted = inspect.signature(cls).parameters
        options = {k: v for k, v in options.items() if k in accepted}
    return cls(**options)
