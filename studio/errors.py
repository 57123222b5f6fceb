"""The studio's one error type: a one-line message for people, raised by library code, shown by the CLI.

Library code raises `StudioError` when its input is unusable (a file it cannot read, an option out of range);
`studio.cli` alone turns it into `studio: error: MESSAGE` on stderr and its exit code (2 unless said otherwise).
"""

from __future__ import annotations

UNUSABLE_INPUT = 2
"""The exit code of unusable input or a wrong option (the CLI's usual error)."""


def one_line(message: object) -> str:
    """`message` as one line: a quoted exception may hold line breaks, the error line must not."""
    return " ".join(part.strip() for part in str(message).splitlines())


class StudioError(Exception):
    """Input the studio cannot use, said in one line for people; `exit_code` is what `studio` exits with."""

    def __init__(self, message: object, exit_code: int = UNUSABLE_INPUT) -> None:
        self.message = one_line(message)
        self.exit_code = exit_code
        super().__init__(self.message)
