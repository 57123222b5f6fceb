"""Page text as HTML text: board-, page- and exception-originated strings are escaped, never markup."""

from __future__ import annotations

import html
from typing import Any


def esc(text: Any) -> str:
    """`text` (any value, via str) escaped for an HTML element's content or a quoted attribute."""
    return html.escape(str(text))
