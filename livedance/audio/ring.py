"""A single-producer single-consumer ring buffer for audio frames.

The producer (an audio callback) only copies into preallocated memory and bumps a
counter: no allocation, no lock. The consumer reads behind it. If the consumer falls
more than the capacity behind, it skips to the newest audio and counts the overrun, so
the sample clock stays aligned with the device.
"""

from __future__ import annotations

import numpy as np


class RingBuffer:
    """`buffer` (capacity, channels) float32 and `counter` (1,) int64 may be given to place
    the ring in shared memory: producer and consumer then live in different processes."""

    def __init__(
        self,
        capacity: int,
        channels: int = 1,
        buffer: np.ndarray | None = None,
        counter: np.ndarray | None = None,
    ) -> None:
        self.capacity = int(capacity)
        self.channels = int(channels)
        self._buf = (
            np.zeros((self.capacity, self.channels), dtype=np.float32) if buffer is None else buffer
        )
        # Total frames ever written; only the producer writes it (one aligned 8-byte store).
        self._count = np.zeros(1, dtype=np.int64) if counter is None else counter
        self._read = 0  # total frames ever consumed (only the consumer writes this)
        self.overrun_frames = 0  # frames lost because the consumer fell behind
        self.overruns = 0  # times that happened

    # -- producer side (real-time safe) --
    def write(self, block: np.ndarray) -> None:
        total = block.shape[0]
        n = total
        skip = 0
        if n > self.capacity:  # cannot hold it all: keep the newest part
            skip = n - self.capacity
            block = block[skip:]
            n = self.capacity
        start = (self._written + skip) % self.capacity
        first = min(n, self.capacity - start)
        self._buf[start : start + first] = block[:first]
        if first < n:
            self._buf[: n - first] = block[first:]
        self._count[0] += total  # publish after the copy; the clock counts every frame

    # -- consumer side --
    @property
    def _written(self) -> int:
        return int(self._count[0])

    @property
    def written(self) -> int:
        return int(self._count[0])

    def available(self) -> int:
        return self._written - self._read

    def read_into(self, out: np.ndarray) -> bool:
        """Copy the next len(out) frames into `out` (shape (n, channels)); False if fewer
        are available. Skips ahead (and counts an overrun) if data was overwritten."""
        n = out.shape[0]
        lag = self._written - self._read
        if lag > self.capacity - n:  # the oldest unread frames are being overwritten
            skip = lag - (self.capacity - n)
            self._read += skip
            self.overrun_frames += skip
            self.overruns += 1
        if self._written - self._read < n:
            return False
        start = self._read % self.capacity
        first = min(n, self.capacity - start)
        out[:first] = self._buf[start : start + first]
        if first < n:
            out[first:] = self._buf[: n - first]
        # If the producer lapped us during the copy, part of `out` is newer audio; the
        # read position moves past what was lost and the loss is counted.
        lapped = self._written - self._read - self.capacity
        if lapped > 0:
            self.overrun_frames += lapped
            self.overruns += 1
            self._read += lapped
        self._read += n
        return True
