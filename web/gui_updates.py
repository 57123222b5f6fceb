"""Checks a GUI update a page sends before viser applies it: a new `value` its input can take, nothing else.

viser 1.1.1 sets whatever attribute a `GuiUpdateMessage` names on the input's internal state (its
callbacks included) and casts the value in an asyncio task, so a malformed update left tracebacks
in the log, or worse, a broken input. The studio's pages only ever send `value`.
"""

from __future__ import annotations

from typing import Any


def update_problem(current_value: Any, updates: Any) -> str | None:
    """Why `updates` cannot be applied to an input holding `current_value`; None when it can.

    The cast is viser's own (a tuple element-wise, to the type of its first element; anything else
    to the type of the current value), tried here first so that a failure is a refusal, not a crash.
    """
    if not isinstance(updates, dict) or not updates:
        return "the update is not a mapping of properties"
    others = sorted(repr(k)[:40] for k in updates if k != "value")
    if others:
        return f"it sets {', '.join(others)}; a page only sets value"
    value = updates["value"]
    try:
        if isinstance(current_value, tuple):
            items = tuple(value)
            if current_value:
                kind = type(current_value[0])
                for item in items:
                    kind(item)
        else:
            type(current_value)(value)
    except Exception as exc:  # the constructor of any value type may raise anything
        return f"the value {repr(value)[:40]} does not fit a {type(current_value).__name__} ({type(exc).__name__})"
    return None
