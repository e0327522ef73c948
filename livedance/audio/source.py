"""The audio source interface: mono float32 at the engine rate, read in fixed-size hops.

`read(n)` returns the next n samples (a buffer reused by the next call) or None once
the stream has ended. `position` is the number of samples delivered so far: the engine's
master clock. `status()` says whether the source is healthy and what went wrong.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

# Samples louder than this (36 dB over full scale) are damage, not audio: clipped to it
# and counted with the non-finite ones.
MAX_SAMPLE = 64.0


@dataclass
class SourceStatus:
    name: str
    running: bool = False
    lost: bool = False  # the device is gone; silence is delivered while it is reopened
    overruns: int = 0  # times the reader fell behind the device and audio was skipped
    overrun_frames: int = 0
    bad_samples: int = 0  # NaN/inf input samples replaced by 0
    message: str = ""


class AudioSource(ABC):
    """Base class. Subclasses fill `_next(out)`; pacing and sanitising happen here."""

    def __init__(self, sample_rate: int, name: str) -> None:
        self.sample_rate = int(sample_rate)
        self.position = 0
        self._status = SourceStatus(name=name)
        self._out: np.ndarray = np.zeros(0, dtype=np.float32)

    def start(self) -> None:
        self._status.running = True

    def stop(self) -> None:
        self._status.running = False

    close = stop  # (the verb every resource of a show answers to: livedance/resource.py)

    def status(self) -> SourceStatus:
        return self._status

    def __enter__(self) -> AudioSource:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def read(self, n: int, timeout: float | None = None) -> np.ndarray | None:
        if self._out.shape[0] != n:
            self._out = np.zeros(n, dtype=np.float32)
        got = self._next(self._out, timeout)
        if not got:
            return None
        bad = ~np.isfinite(self._out)
        if bad.any():  # never let NaN/inf reach the features
            self._status.bad_samples += int(bad.sum())
            self._out[bad] = 0.0
        big = np.abs(self._out) > MAX_SAMPLE
        if big.any():  # a damaged float file's 1e38 would square to inf in the features
            self._status.bad_samples += int(big.sum())
            np.clip(self._out, -MAX_SAMPLE, MAX_SAMPLE, out=self._out)
        self.position += n
        return self._out

    @abstractmethod
    def _next(self, out: np.ndarray, timeout: float | None) -> bool:
        """Fill `out` with the next samples; False at the end of the stream."""


class Pacer:
    """Sleeps so that sample `pos` is delivered no earlier than its time on a wall clock
    started at the first call: real-time playback of a file or generator."""

    def __init__(self, sample_rate: int) -> None:
        self.sample_rate = sample_rate
        self._t0: float | None = None

    def wait_until(self, pos: int) -> None:
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now
            return
        delay = self._t0 + pos / self.sample_rate - now
        if delay > 0:
            time.sleep(delay)


class ArraySource(AudioSource):
    """Samples already in memory (mono float32 at `sample_rate`), as fast as possible:
    offline renders and reports run them through the live engine."""

    def __init__(self, audio: np.ndarray, sample_rate: int = 48000, name: str = "array") -> None:
        super().__init__(sample_rate, name)
        self.audio = np.asarray(audio, dtype=np.float32).reshape(-1)
        self.latency_s = 0.0

    def _next(self, out: np.ndarray, timeout: float | None) -> bool:
        i = self.position
        if i + len(out) > len(self.audio):
            return False
        out[:] = self.audio[i : i + len(out)]
        return True
