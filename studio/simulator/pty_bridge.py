"""The simulated board on a pseudo-terminal: any serial tool (the studio, MotionCal, a terminal) can open it.

`PtyBridge(transport, link)` creates a pty, points the symlink `link` at its slave side, and
`pump()` moves the simulator's bytes to the pty and the host's writes back to the simulator.
POSIX only (os.openpty).
"""

from __future__ import annotations

import os
import select
import tty
from pathlib import Path

from studio.transports.sim import SimTransport


class PtyBridge:
    """Serves one SimTransport on a pty; call `pump()` in a loop, `close()` at the end."""

    def __init__(self, transport: SimTransport, link: str | Path) -> None:
        self.transport = transport
        self.link = Path(link)
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline: bytes pass unchanged like on a USB-CDC port
        os.set_blocking(self.master, False)
        if self.link.is_symlink() or self.link.exists():
            if not self.link.is_symlink():
                raise FileExistsError(f"{self.link} exists and is not a symlink; not replacing it")
            self.link.unlink()
        self.link.symlink_to(os.ttyname(self.slave))
        self.bytes_out = 0
        self.bytes_in = 0
        self._backlog = b""

    @property
    def slave_path(self) -> str:
        return os.ttyname(self.slave)

    def pump(self, timeout_s: float = 0.01) -> None:
        """Moves what is due each way; waits at most about `timeout_s`."""
        readable, _, _ = select.select([self.master], [], [], 0)
        if readable:
            try:
                data = os.read(self.master, 4096)
            except OSError:
                data = b""
            if data:
                self.bytes_in += len(data)
                self.transport.write(data)
        if not self._backlog:
            self._backlog = self.transport.read(4096, timeout_s)
        if self._backlog:
            try:
                n = os.write(self.master, self._backlog)
            except BlockingIOError:
                n = 0  # nobody is reading: the pty buffer is full, keep the bytes for later
            self.bytes_out += n
            self._backlog = self._backlog[n:]

    def close(self) -> None:
        if self.link.is_symlink():
            self.link.unlink()
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self.transport.close()
