"""The rolling feature window: the last N frames as one contiguous array, with no copy
per frame. Each frame is written twice, at i and i + N, so rows [i+1, i+1+N) are always
the newest N frames in time order."""

from __future__ import annotations

import numpy as np


class RollingWindow:
    def __init__(self, frames: int, dim: int, fill: float = 0.0) -> None:
        self.frames = frames
        self.dim = dim
        self._buf = np.full((2 * frames, dim), fill, dtype=np.float32)
        self._i = frames - 1  # slot of the newest frame
        self.count = 0  # frames pushed so far

    def push(self, frame: np.ndarray) -> None:
        i = (self._i + 1) % self.frames
        self._buf[i] = frame
        self._buf[i + self.frames] = frame
        self._i = i
        self.count += 1

    def view(self) -> np.ndarray:
        """(frames, dim) oldest first; a view that the next push changes. Copy to keep."""
        start = self._i + 1
        return self._buf[start : start + self.frames]

    def latest(self) -> np.ndarray:
        return self._buf[self._i]
