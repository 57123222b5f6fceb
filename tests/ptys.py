"""Real pseudo-terminals standing in for USB-CDC boards: a pty pair behind a stable symlink."""

from __future__ import annotations

import os
import tty
from pathlib import Path


class PtyBoard:
    """The board end of a pty; `link` is the stable path the studio opens (like /dev/serial/by-id/...)."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.master = -1
        self.slave = -1
        self.plug()

    def plug(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        if self.link.is_symlink() or self.link.exists():
            self.link.unlink()
        self.link.symlink_to(os.ttyname(self.slave))

    def unplug(self) -> None:
        """The cable is pulled: both ends close and the device node goes away."""
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.link.is_symlink():
            self.link.unlink()
        self.master = self.slave = -1

    def send(self, data: bytes) -> None:
        os.write(self.master, data)

    def receive(self, n: int = 4096) -> bytes:
        return os.read(self.master, n)

    def close(self) -> None:
        self.unplug()
