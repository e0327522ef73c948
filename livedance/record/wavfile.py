"""A float32 WAV written as it grows: the header's sizes are patched at every flush, so a
file cut off by a crash still opens with everything up to the last flush (any reader).
Writes are unbuffered and whole: a write that fails (a full disk) is cut back with
`cut_back()`, which leaves the samples written before it and a header that says so."""

from __future__ import annotations

import errno
import os
import struct
from pathlib import Path

import numpy as np


class GrowingWav:
    def __init__(self, path: str | Path, sample_rate: int, channels: int = 1) -> None:
        self.path = Path(path)
        self.sample_rate, self.channels = int(sample_rate), int(channels)
        self.f = open(self.path, "wb", buffering=0)  # kept open while recording
        self.frames = 0  # whole frames written
        self._head = len(self._header(0))
        self._put(self._header(0))

    def _header(self, data_bytes: int) -> bytes:
        block = 4 * self.channels
        fmt = struct.pack(
            "<HHIIHH", 3, self.channels, self.sample_rate, self.sample_rate * block, block, 32
        )  # 3 = IEEE float
        fact = struct.pack("<4sII", b"fact", 4, data_bytes // block)
        return (
            struct.pack("<4sI4s", b"RIFF", 4 + 8 + len(fmt) + len(fact) + 8 + data_bytes, b"WAVE")
            + struct.pack("<4sI", b"fmt ", len(fmt))
            + fmt
            + fact
            + struct.pack("<4sI", b"data", data_bytes)
        )

    def _put(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = self.f.write(view)
            if not n:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path))
            view = view[n:]

    def write(self, samples: np.ndarray) -> None:
        a = np.asarray(samples, np.float32)
        self._put(a.tobytes())
        self.frames += a.shape[0] // self.channels if a.ndim == 1 else a.shape[0]

    def flush(self) -> None:
        """Patch the sizes in the header for what is written so far (in place: it needs
        no room on the disk)."""
        os.pwrite(self.f.fileno(), self._header(self.frames * 4 * self.channels), 0)

    def sync(self) -> None:
        os.fsync(self.f.fileno())

    def cut_back(self) -> None:
        """After a failed write: the file ends at its last whole frame written, and the
        header says so."""
        end = self._head + self.frames * 4 * self.channels
        os.ftruncate(self.f.fileno(), end)
        self.f.seek(end)
        self.flush()

    def close(self) -> None:
        if not self.f.closed:
            try:
                self.flush()
            finally:
                self.f.close()
