"""A fixed-capacity ring buffer of float rows, for chart windows and point clouds."""

from __future__ import annotations

import numpy as np


class RingBuffer:
    """Keeps the newest `capacity` rows of `width` floats; `view()` returns them oldest first (a copy)."""

    def __init__(self, capacity: int, width: int) -> None:
        if capacity < 1 or width < 1:
            raise ValueError("ring buffer capacity and width must be positive")
        self._data = np.full((capacity, width), np.nan)
        self._next = 0
        self._count = 0

    @property
    def capacity(self) -> int:
        return self._data.shape[0]

    def __len__(self) -> int:
        return self._count

    def append(self, row) -> None:
        self._data[self._next] = row
        self._next = (self._next + 1) % self.capacity
        self._count = min(self._count + 1, self.capacity)

    def clear(self) -> None:
        self._next = 0
        self._count = 0

    def tail(self, n: int) -> np.ndarray:
        """The newest `n` rows (fewer when fewer are held), oldest first (a copy)."""
        n = max(0, min(n, self._count))
        idx = (self._next - n + np.arange(n)) % self.capacity
        out = self._data[idx]
        out.setflags(write=False)
        return out

    def view(self) -> np.ndarray:
        if self._count < self.capacity:
            out = self._data[: self._count].copy()
        else:
            out = np.concatenate((self._data[self._next:], self._data[: self._next]))
        out.setflags(write=False)
        return out
