"""Rehearsal recording: a take folder per start, written by its own thread so the audio
callback and the output tick only append to queues (no I/O, no locks held).

A take (DIR/take-NNN/) holds:
- session.json: format, livedance version, fps, sample rate, start time, model, and at a
  stop "complete": true with the duration (the take's wall time, first pose to last)
  and the poses kept (ticks); a crew's take is format 2 with "dancers": N (written
  before its first crew tick reaches the stream; a solo take stays format 1, as before);
- config.toml: the effective configuration; the model used is named by its SHA-256 and
  stored once per recording folder, content-addressed (DIR/models/SHA.onnx), after the
  first poses are written and only where the disk keeps room for MODEL_ROOM_S more of the
  take (a small disk keeps the poses; session.json then names the model by hash only);
- audio.wav: the input audio (float32), header patched at every flush;
- stream.ldr: poses with audio-clock and wall timestamps (a crew's tick: one record with
  every dancer's pose), every OSC event (beats with
  tempo, onsets, levels, status), control events (the last value of each parameter per
  tick: a flood of one control is one record a tick), features (see record/stream.py).
Everything is flushed every 0.25 s and fsynced every second: a SIGKILL at any moment
loses at most the last quarter second, a power cut at most a second. The free space is
checked at the start (the log says how many minutes fit). A write error (disk full) stops
the recording with a message naming the take and what it kept: the files are cut back to
their last whole record (no half-written record, no partial file), session.json is
closed (rewritten in place when there is no room for a new copy), and the show goes on.
A start that fails leaves nothing behind.
A take lasts at least MIN_TAKE_S: a stop sooner than that is deferred, and a start while
it is pending continues the same take (a flurry of record toggles makes one take, not
thirty).
"""

from __future__ import annotations

import errno
import hashlib
import json
import logging
import os
import shutil
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from livedance import __version__
from livedance.engine.pose import Pose
from livedance.record.stream import (
    CONTROL,
    CREW_COUNT,
    EVENT,
    MAGIC,
    POSE_FLOATS,
    POSE_HEAD,
    crew_record,
    features_record,
    json_record,
    pose_record,
)
from livedance.record.wavfile import GrowingWav
from livedance.resource import Closing
from livedance.throttle import ThrottledLog

log = logging.getLogger(__name__)
FLUSH_S = 0.25
FSYNC_S = 1.0
FORMAT = 1
CREW_FORMAT = 2  # a take with a crew (session.json "dancers", CREW records)
MIN_TAKE_S = 1.0
# session.json is written padded to this size, so that closing a take on a full disk can
# rewrite it in place (no new blocks) when a new copy does not fit.
META_BYTES = 4096
# A take starts only where this much of it fits; the log warns below LOW_SPACE_S.
MIN_FREE_S = 2.0
LOW_SPACE_S = 30 * 60.0
# The model is copied only where the disk keeps room for this much more of the take.
MODEL_ROOM_S = 10 * 60.0
# Bytes a second of stream.ldr besides the poses (features, levels, beats, status).
STREAM_EXTRA = 157 + 80


def next_take(root: Path) -> Path:
    n = 1
    existing = sorted(root.glob("take-*")) if root.is_dir() else []
    for p in existing:
        try:
            n = max(n, int(p.name.split("-")[1]) + 1)
        except (IndexError, ValueError):
            continue
    return root / f"take-{n:03d}"


def _size(n: float) -> str:
    for unit, k in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= k:
            return f"{n / k:.1f} {unit}"
    return f"{int(n)} bytes"


def _write_all(f, data: bytes) -> None:
    """Write all of `data` to an unbuffered file (a short write is retried; one that
    writes nothing is a full disk)."""
    view = memoryview(data)
    while view:
        n = f.write(view)
        if not n:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), f.name)
        view = view[n:]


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
        dancers: int = 1,
    ) -> None:
        """`dancers`: the crew the show starts with, for the free-space estimate (the
        take's format and dancer count come from the poses themselves)."""
        self.root = Path(root)
        self.dancers = max(1, dancers)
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
        self._warn = ThrottledLog(log, interval=5.0, level=logging.ERROR)
        self._digest: tuple[tuple, str] | None = None  # ((path, size, mtime), sha256)
        self._meta: dict = {}
        # What the writer has committed to disk (whole records only): poses, the wall
        # time of the last one, and the byte sizes the files are cut back to on an error.
        self.poses = 0
        self._wall0 = self._wall = 0.0
        self._stream_good = 0

    @property
    def active(self) -> bool:
        return self._active

    def bytes_per_second(self) -> float:
        """What a take writes a second: poses and the rest of the stream, and the audio."""
        n = self.dancers
        pose = 9 + POSE_HEAD.size + 4 * POSE_FLOATS * n + (CREW_COUNT.size if n > 1 else 0)
        audio = 4 * self.sample_rate * self.channels if self.record_audio else 0
        return self.fps * (pose + STREAM_EXTRA) + audio

    # -- control --
    def start(self) -> Path | None:
        if self._active:
            self._stop_at = None  # a stop was pending: the take goes on
            return self.take
        if self._thread is not None:  # a deferred stop ended the last take: reap it
            self._thread.join(timeout=10)
            self._thread = None
        take: Path | None = None
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            free = shutil.disk_usage(self.root).free
            rate = self.bytes_per_second()
            if free < MIN_FREE_S * rate + 2 * META_BYTES:
                raise OSError(
                    errno.ENOSPC,
                    f"only {_size(free)} free, less than {MIN_FREE_S:g} s of take "
                    f"({_size(rate)} a second)",
                    str(self.root),
                )
            take = next_take(self.root)
            take.mkdir()
            self.take = take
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
            _write_file(take / "config.toml", self.config_toml.encode())
        except OSError as exc:
            if take is not None:
                _remove_take(take)
            self.take = None
            self.error = f"cannot record to {exc.filename or self.root}: {exc.strerror or exc}"
            self._warn("start", "%s", self.error)
            return None
        self.error = None
        self._q.clear()
        self._stop.clear()
        self._t0 = time.monotonic()
        self._last_t = 0.0
        self.poses, self._stream_good = 0, 0
        self._wall0 = self._wall = 0.0
        self._thread = threading.Thread(target=self._writer, name="livedance-recorder", daemon=True)
        self._active = True
        self._thread.start()
        self.takes.append(take)
        minutes = (free - 2 * META_BYTES) / rate / 60.0
        (log.warning if minutes * 60 < LOW_SPACE_S else log.info)(
            "recording to %s: %s free on its disk, about %s of take (%s a second)",
            take,
            _size(free),
            f"{minutes * 60:.0f} s"
            if minutes < 1
            else f"{minutes:.1f} minutes"
            if minutes < 100
            else f"{minutes / 60:.0f} hours",
            _size(rate),
        )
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
    def pose(self, pose: Pose) -> None:
        if self._active:
            self._last_t = pose.seconds
            self._q.append(
                (
                    "p",
                    pose.frame,
                    pose.seconds,
                    time.monotonic() - self._t0,
                    pose.phase,
                    pose.positions,
                    pose.quats,
                    pose.trans,
                    pose.euler,
                    pose.crew,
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
        """session.json, padded to META_BYTES: by a new copy renamed over it, or, where
        the disk has no room for one, rewritten in place."""
        assert self.take is not None  # only while a take is open
        text = json.dumps(self._meta, indent=1).encode()
        data = text + b" " * max(0, META_BYTES - 1 - len(text)) + b"\n"
        path = self.take / "session.json"
        tmp = path.with_name(path.name + ".tmp")
        try:
            _write_file(tmp, data)
            os.replace(tmp, path)
        except OSError as exc:
            _unlink(tmp)
            try:
                room = path.stat().st_size
            except OSError:
                raise exc from None
            if room < len(data):
                raise
            fd = os.open(path, os.O_WRONLY)
            try:
                os.pwrite(fd, data, 0)
                os.fsync(fd)
            finally:
                os.close(fd)

    def _writer(self) -> None:
        take = self.take
        assert take is not None  # the writer runs for an open take
        wav = stream = None
        self._pending: dict = {}  # control records since the last pose, coalesced
        try:
            try:
                stream = open(take / "stream.ldr", "wb", buffering=0)
                _write_all(stream, MAGIC)
                self._stream_good = len(MAGIC)
                if self.record_audio:
                    wav = GrowingWav(take / "audio.wav", self.sample_rate, self.channels)
                last_flush = last_sync = time.monotonic()
                model_done = False
                while True:
                    due = self._stop_at
                    if due is not None and time.monotonic() >= due:
                        self._active = False  # the deferred stop: taps stop appending
                        self._stop.set()
                    stopping = self._stop.is_set()
                    self._drain(stream, wav, final=stopping)
                    now = time.monotonic()
                    if stopping or now - last_flush >= FLUSH_S:
                        if wav:
                            wav.flush()
                        last_flush = now
                    if stopping or now - last_sync >= FSYNC_S:
                        os.fsync(stream.fileno())
                        if wav:
                            wav.sync()
                        last_sync = now
                    if not model_done and (self.poses or stopping):
                        model_done = True  # the poses first, then the model
                        self._store_model(take)
                    if stopping:
                        break
                    self._stop.wait(0.05)
            except OSError as exc:
                self._active = False
                self._failed(take, stream, wav, exc)
                return
            self._meta.update(self._kept(), complete=True)
            try:
                self._write_meta()
            except OSError as exc:
                self.error = (
                    f"recording stopped: {take}: the poses are kept but session.json "
                    f"could not be closed ({exc.strerror or exc})"
                )
                log.error("%s", self.error)
                return
            log.info("recording stopped: %s (%s)", take, self._summary())
        finally:
            for f in (stream, wav):
                try:
                    if f is not None:
                        f.close()
                except OSError:
                    pass
            self._q.clear()

    def duration(self) -> float:
        """The take's length: wall time from its first pose written to its last (what
        replay plays and reports)."""
        return self._wall - self._wall0 if self.poses else 0.0

    def _kept(self) -> dict:
        return {"duration_s": round(self.duration(), 3), "poses": self.poses}

    def _summary(self) -> str:
        return f"{self.duration():.1f} s, {self.poses} poses"

    def _failed(self, take: Path, stream, wav, exc: OSError) -> None:
        """A write failed (disk full): cut the files back to their last whole record,
        close session.json, and say what is kept."""
        why = f"{exc.filename or take}: {exc.strerror or exc}"
        try:
            if stream is not None:
                os.ftruncate(stream.fileno(), self._stream_good)
            if wav is not None:
                wav.cut_back()
        except OSError as cut:
            log.debug("cutting the take back failed: %s", cut)
        if self.poses == 0:
            _remove_take(take)
            self.error = (
                f"recording stopped: {why}; no pose had been written, so {take} is "
                "removed; the show goes on"
            )
        else:
            self._meta.update(self._kept(), complete=True, stopped=why)
            try:
                self._write_meta()
                closed = ""
            except OSError as meta_exc:
                closed = f" (session.json not closed: {meta_exc.strerror or meta_exc})"
            self.error = (
                f"recording stopped: {why}; the take up to here ({self._summary()}) is "
                f"kept in {take}{closed}, the show goes on"
            )
        log.error("%s", self.error)

    def _drain(self, stream, wav, final: bool = False) -> None:
        """Write what the taps queued, as whole records. Control records are held until
        the next pose (or the end): within a tick, a parameter keeps its last value."""
        q = self._q
        out: list[bytes] = []
        hops: list[np.ndarray] = []
        pending = self._pending
        poses, wall = self.poses, self._wall
        while q:
            item = q.popleft()
            tag = item[0]
            if tag == "p":
                _, frame, seconds, w, phase, pos, quat, trans, euler, crew = item
                if pending:
                    out.extend(pending.values())
                    pending.clear()
                if len(crew) > 1:
                    if len(crew) > self._meta.get("dancers", 1):
                        self._crew_meta(len(crew))  # before its first record is written
                    out.append(crew_record(frame, seconds, w, phase, [_arrays(d) for d in crew]))
                else:
                    if euler is None:
                        euler = np.zeros((24, 3), np.float32)
                    out.append(pose_record(frame, seconds, w, phase, pos, quat, trans, euler))
                if poses == 0:
                    self._wall0 = w
                poses, wall = poses + 1, w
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
                    hops.append(hop)
                out.append(features_record(frame, feats))
            elif tag == "c":
                _, t, kind, name, value = item
                key = (kind, name) if kind == "param" else (kind, name, len(pending))
                pending.pop(key, None)  # a later value of the same parameter replaces it
                pending[key] = json_record(
                    CONTROL, {"t": t, "kind": kind, "name": name, "value": _plain(value)}
                )
        if final and pending:
            out.extend(pending.values())
            pending.clear()
        if hops:
            wav.write(np.concatenate(hops))
        if out:
            data = b"".join(out)
            _write_all(stream, data)
            self._stream_good += len(data)
        self.poses, self._wall = poses, wall

    def _crew_meta(self, n: int) -> None:
        """The take holds a crew of `n` (format 2): session.json says so before the
        stream holds a record an older reader would skip."""
        self._meta.update(format=CREW_FORMAT, dancers=n)
        self.dancers = max(self.dancers, n)
        self._write_meta()

    def _model_digest(self, path: Path) -> str:
        st = path.stat()
        key = (str(path), st.st_size, st.st_mtime_ns)
        if self._digest is None or self._digest[0] != key:
            h = hashlib.sha256()
            with open(path, "rb") as f:
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    h.update(chunk)
            self._digest = (key, h.hexdigest())
        return self._digest[1]

    def _store_model(self, take: Path) -> None:
        """Name the model by its hash in session.json, and store it once per recording
        folder (DIR/models/SHA.onnx) where the disk keeps room for MODEL_ROOM_S more of
        the take; never a partial copy."""
        if self.model_path is None or not self.model_path.is_file():
            return
        try:
            digest = self._model_digest(self.model_path)
        except OSError as exc:
            log.warning("the model %s is not recorded: %s", self.model_path, exc.strerror)
            return
        dst = self.root / "models" / f"{digest[:16]}.onnx"
        tmp = dst.with_name(dst.name + ".partial")
        ref: dict = {"file": None, "source": str(self.model_path), "sha256": digest}
        if dst.is_file():
            ref["file"] = os.path.relpath(dst, take)
        else:
            _unlink(tmp)  # a copy a crash cut short: never left behind
            try:
                size = self.model_path.stat().st_size
                free = shutil.disk_usage(self.root).free
            except OSError:
                size, free = 0, -1
            room = MODEL_ROOM_S * self.bytes_per_second()
            if free - size >= room:
                try:
                    dst.parent.mkdir(exist_ok=True)
                    shutil.copyfile(self.model_path, tmp)
                    os.replace(tmp, dst)
                    ref["file"] = os.path.relpath(dst, take)
                except OSError as exc:
                    _unlink(tmp)
                    log.warning(
                        "the model is not copied into %s (%s); session.json names it by "
                        "its SHA-256",
                        self.root,
                        exc.strerror or exc,
                    )
            else:
                log.warning(
                    "the model (%s) is not copied into %s: %s free would then hold less "
                    "than %d minutes more of the take; session.json names it by its "
                    "SHA-256 (%s)",
                    _size(size),
                    self.root,
                    _size(free),
                    MODEL_ROOM_S // 60,
                    digest[:16],
                )
        self._meta["model"] = ref
        self._write_meta()


def _arrays(pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A crew dancer's arrays as recorded (no Euler angles: zeros, as for a solo pose)."""
    euler = pose.euler if pose.euler is not None else np.zeros((24, 3), np.float32)
    return pose.positions, pose.quats, pose.trans, euler


def _write_file(path: Path, data: bytes) -> None:
    """A whole file, fsynced, or none: a failed write removes what it began."""
    try:
        with open(path, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except OSError:
        _unlink(path)
        raise


def _unlink(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _remove_take(take: Path) -> None:
    """A take that never held a pose, removed: the files the recorder writes, then the
    folder if that leaves it empty."""
    for name in ("session.json", "session.json.tmp", "config.toml", "stream.ldr", "audio.wav"):
        _unlink(take / name)
    try:
        take.rmdir()
    except OSError:
        pass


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
