"""Argparse types for the commands' numeric options: a bad value is argparse's one-line error (exit 2) at parse time.

Not a command (the leading underscore keeps `studio.cli` from listing it).
"""

from __future__ import annotations

import argparse
import math


def positive_number(text: str) -> float:
    """A finite number above 0 (`--duration -1`, `nan` or `inf` are refused before anything starts)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, not {text!r}")
    return value


def count(text: str) -> int:
    """A whole number of 0 or more (`--limit -1` is refused)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number of 0 or more, not {text!r}")
    return value
