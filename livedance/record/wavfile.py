"""A float32 WAV written as it grows: the header's sizes are patched at every flush, so a
file cut off by a crash still opens with everything up to the last flush (any reader)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np


class GrowingWav:
    def __init__(self, path: str | Path, sample_rate: int, channels: int = 1) -> None:
        self.path = Path(path)
        self.sample_rate, self.channels = int(sample_rate), int(channels)
        self.f = open(self.path, "wb")  # kept open while recording
        self.frames = 0
        self.f.write(self._header(0))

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

    def write(self, samples: np.ndarray) -> None:
        a = np.asarray(samples, np.float32)
        self.f.write(a.tobytes())
        self.frames += a.shape[0]

    def flush(self) -> None:
        """Patch the sizes in the header for what is written so far, then flush."""
        pos = self.f.tell()
        self.f.seek(0)
        self.f.write(self._header(self.frames * 4 * self.channels))
        self.f.seek(pos)
        self.f.flush()

    def close(self) -> None:
        if not self.f.closed:
            self.flush()
            self.f.close()
