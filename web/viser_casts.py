"""Makes viser's per-assignment type work cheap: the numpy hints built once, each props class's hints read once.

viser 1.1.1 (pinned in pyproject.toml) casts every value assigned to a handle's property
(`AssignablePropsBase._cast_value_recursive`): it compares the property's hint with
`npt.NDArray[np.float16]`, `[np.float32]`, `[np.float64]` and `[np.uint8]`, building each of those
typing aliases anew on every call, and again for every element of a tuple of arrays (a chart's data).
Sixty tabs' panels and charts made ~4,000 such calls a second, about a tenth of a core spent on
typing's bookkeeping. Each handle also reads its props class's type hints (`typing.get_type_hints`,
~1.4 ms) the first time one of its properties is set, so that a tab's eighty handles cost ~0.1 s
and sixty tabs opened at once ~7 s of the interpreter.

`install()` replaces the two with equivalents: the same comparisons against aliases built once,
and the hints of each props class read once for all its handles (the dict viser only reads). The
casts' results are viser's own (tests/test_web_rates.py checks them against the original).
"""

from __future__ import annotations

import functools
from typing import Any, get_type_hints

import numpy as np
import numpy.typing as npt
from viser import _assignable_props_api as props_api

_FLOAT_CASTS = ((npt.NDArray[np.float16], np.float16), (npt.NDArray[np.float32], np.float32),
                (npt.NDArray[np.float64], np.float64))
_UINT8 = npt.NDArray[np.uint8]


def cast_value(self, hint: Any, value: Any, prop_name: str) -> Any:
    """viser's `_cast_value_recursive`, the aliases it compares with built once (see the module docstring)."""
    for alias, dtype in _FLOAT_CASTS:
        if hint == alias:
            return np.asarray(value).astype(dtype)
    if hint == _UINT8 and "color" in prop_name:
        return props_api.colors_to_uint8(value)
    if isinstance(value, np.ndarray):
        return value
    args = getattr(hint, "__args__", None)
    if (isinstance(value, tuple) and getattr(hint, "__origin__", None) is tuple and args is not None
            and len(args) == 2 and args[1] is ...):
        return tuple(cast_value(self, args[0], item, prop_name) for item in value)
    return value


@functools.cache
def props_hints(props_class: type) -> dict[str, Any]:
    """The type hints of one props class, read once for every handle of it."""
    return get_type_hints(props_class)


def _prop_hints(self) -> dict[str, Any]:
    return props_hints(type(self._impl.props))


ORIGINAL_CAST = props_api.AssignablePropsBase._cast_value_recursive
"""viser's own cast, kept for the tests' comparison."""


def install() -> None:
    """Puts the two in viser's handle base class (idempotent)."""
    base = props_api.AssignablePropsBase
    base._cast_value_recursive = cast_value
    base._prop_hints = property(_prop_hints)
