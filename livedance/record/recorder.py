"""Rehearsal recording: a take folder per start, written by its own thread so the audio
callback and the output tick only append to queues (no I/O, no locks held).

A take (DIR/take-NNN/) holds:
- session.json: format, livedance version, fps, sample rate, start time, model, and at a
  clean stop "complete": true with the duration;
- config.toml: the effective configuration; the model used is stored once per recording
  folder, content-addressed (DIR/models/SHA.onnx), and session.json names it;
- audio.wav: the input audio (float32), header patched at every flush;
- stream.ldr: poses with audio-clock and wall timestamps, every OSC event (beats with
  tempo, onsets, levels, status), control events, features (see record/stream.py).
Everything is flushed every 0.25 s and fsynced every second: a SIGKILL at any moment
loses at most the last quarter second, a power cut at most a second. A write error (disk
full) stops the recording with a clear message naming the take; the show goes on.
A take lasts at least MIN_TAKE_S: a stop sooner than that is deferred, and a start while
it is pending continues the same take (a flurry of record toggles makes one take, not
thirty).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from livedance import __version__
from livedance.config import write_text_atomic
from livedance.record.stream import (
    CONTROL,
    EVENT,
    MAGIC,
    features_record,
    json_record,
    pose_record,
)
from livedance.record.wavfile import GrowingWav
from livedance.resource import Closing

log = logging.getLogger(__name__)
FLUSH_S = 0.25
FSYNC_S = 1.0
FORMAT = 1
MIN_TAKE_S = 1.0


def next_take(root: Path) -> Path:
    n = 1
    existing = sorted(root.glob("take-*")) if root.is_dir() else []
    for p in existing:
        try:
            n = max(n, int(p.name.split("-")[1]) + 1)
        except (IndexError, ValueError):
            continue
    return root / f"take-{n:03d}"


class Recorder(Closing):
    """start() opens a new take, stop() closes it; the tap methods are called from the
    engine's threads and only append to queues."""

    needs_euler = True  # record Euler angles too, so a replay to a `td` target is exact

    def __init__(
        self,
        root: str | Path,
        sample_rate: int,
        fps: int,
        channels: int = 1,
        config_toml: str = "",
        model_path: str | Path | None = None,
        record_audio: bool = True,
    ) -> None:
        self.root = Path(root)
        self.sample_rate, self.fps, self.channels = sample_rate, fps, channels
        self.config_toml = config_toml
        self.model_path = Path(model_path) if model_path else None
        self.record_audio = record_audio
        self.take: Path | None = None
        self.error: str | None = None
        self.takes: list[Path] = []
        self._q: deque = deque()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t0 = 0.0
        self._last_t = 0.0
        self._active = False
        self._stop_at: float | None = None  # a deferred stop (monotonic time)

    @property
    def active(self) -> bool:
        return self._active

    # -- control --
    def start(self) -> Path | None:
        if self._active:
            self._stop_at = None  # a stop was pending: the take goes on
            return self.take
        if self._thread is not None:  # a deferred stop ended the last take: reap it
            self._thread.join(timeout=10)
            self._thread = None
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            take = next_take(self.root)
            take.mkdir()
        except OSError as exc:
            self.error = f"cannot record to {exc.filename or self.root}: {exc.strerror or exc}"
            log.error("%s", self.error)
            return None
        self.take, self.error = take, None
        self._q.clear()
        self._stop.clear()
        self._t0 = time.monotonic()
        self._meta = {
            "format": FORMAT,
            "livedance": _version(),
            "fps": self.fps,
            "sample_rate": self.sample_rate,
            "channels": self.channels,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "complete": False,
            "audio": "audio.wav" if self.record_audio else None,
            "model": None,
        }
        self._write_meta()
        (take / "config.toml").write_text(self.config_toml)
        self._thread = threading.Thread(target=self._writer, name="livedance-recorder", daemon=True)
        self._active = True
        self._thread.start()
        self.takes.append(take)
        log.info("recording to %s", take)
        return take

    def stop(self, now: bool = False) -> None:
        """End the take; one younger than MIN_TAKE_S ends when it reaches that age (unless
        `now`: the show is closing)."""
        if not self._active and self._thread is None:
            return
        if not now and self._active and time.monotonic() - self._t0 < MIN_TAKE_S:
            self._stop_at = self._t0 + MIN_TAKE_S
            return
        self._stop_at = None
        self._active = False
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None

    def close(self) -> None:
        self.stop(now=True)

    # -- taps (real-time threads: append only) --
    def pose(
        self,
        frame: int,
        seconds: float,
        phase: float,
        positions: np.ndarray,
        quats: np.ndarray,
        trans: np.ndarray,
        euler: np.ndarray | None,
    ) -> None:
        if self._active:
            self._last_t = seconds
            self._q.append(
                (
                    "p",
                    frame,
                    seconds,
                    time.monotonic() - self._t0,
                    phase,
                    positions,
                    quats,
                    trans,
                    euler,
                )
            )

    def event(self, address: str, types: str, args: tuple) -> None:
        if self._active:
            self._q.append(("e", self._last_t, address, types, args))

    def audio(self, hop: np.ndarray, frame: int, feats: np.ndarray) -> None:
        if self._active:
            self._q.append(("a", hop.copy(), frame, feats.copy()))

    def control(self, kind: str, name: str, value: Any) -> None:
        if self._active:
            self._q.append(("c", self._last_t, kind, name, value))

    # -- writer thread --
    def _write_meta(self) -> None:
        assert self.take is not None  # only while a take is open
        write_text_atomic(self.take / "session.json", json.dumps(self._meta, indent=1))

    def _writer(self) -> None:
        take = self.take
        assert take is not None  # the writer runs for an open take
        wav = stream = None
        try:
            stream = open(take / "stream.ldr", "wb")
            stream.write(MAGIC)
            if self.record_audio:
                wav = GrowingWav(take / "audio.wav", self.sample_rate, self.channels)
            self._copy_model(take)
            last_flush = last_sync = time.monotonic()
            while True:
                due = self._stop_at
                if due is not None and time.monotonic() >= due:
                    self._active = False  # the deferred stop: taps stop appending
                    self._stop.set()
                stopping = self._stop.is_set()
                self._drain(stream, wav)
                now = time.monotonic()
                if stopping or now - last_flush >= FLUSH_S:
                    if wav:
                        wav.flush()
                    stream.flush()
                    last_flush = now
                if stopping or now - last_sync >= FSYNC_S:
                    os.fsync(stream.fileno())
                    if wav:
                        os.fsync(wav.f.fileno())
                    last_sync = now
                if stopping:
                    break
                self._stop.wait(0.05)
            self._meta.update(complete=True, duration_s=round(self._last_t, 3))
            self._write_meta()
            log.info("recording stopped: %s", take)
        except OSError as exc:
            self._active = False
            self.error = (
                f"recording stopped: {exc.filename or take}: {exc.strerror or exc}; "
                f"the take up to here is kept in {take}, the show goes on"
            )
            log.error("%s", self.error)
        finally:
            for f in (stream, wav):
                try:
                    if f is not None:
                        f.close()
                except OSError:
                    pass
            self._q.clear()

    def _drain(self, stream, wav) -> None:
        q = self._q
        out = []
        while q:
            item = q.popleft()
            tag = item[0]
            if tag == "p":
                _, frame, seconds, wall, phase, pos, quat, trans, euler = item
                if euler is None:
                    euler = np.zeros((24, 3), np.float32)
                out.append(pose_record(frame, seconds, wall, phase, pos, quat, trans, euler))
            elif tag == "e":
                _, t, address, types, args = item
                out.append(
                    json_record(
                        EVENT, {"t": t, "a": address, "ty": types, "v": [_plain(a) for a in args]}
                    )
                )
            elif tag == "a":
                _, hop, frame, feats = item
                if wav is not None:
                    wav.write(hop)
                out.append(features_record(frame, feats))
            elif tag == "c":
                _, t, kind, name, value = item
                out.append(
                    json_record(
                        CONTROL, {"t": t, "kind": kind, "name": name, "value": _plain(value)}
                    )
                )
        if out:
            stream.write(b"".join(out))

    def _copy_model(self, take: Path) -> None:
        """The model, stored once per recording folder under its content hash."""
        if self.model_path is None or not self.model_path.is_file():
            return
        data = self.model_path.read_bytes()
        digest = hashlib.sha256(data).hexdigest()
        dst = self.root / "models" / f"{digest[:16]}.onnx"
        if not dst.is_file():
            try:
                dst.parent.mkdir(exist_ok=True)
                tmp = dst.with_name(dst.name + ".partial")
                tmp.write_bytes(data)
                os.replace(tmp, dst)
            except OSError as exc:  # name the recording, not the model we copied from
                raise OSError(exc.errno, exc.strerror, str(dst)) from None
        self._meta["model"] = {
            "file": os.path.relpath(dst, take),
            "source": str(self.model_path),
            "sha256": digest,
        }
        self._write_meta()


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def _version() -> str:
    return __version__
