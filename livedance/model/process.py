"""The model step in a process of its own ([model] process = true).

The show's audio, tick and window threads share one interpreter lock; onnxruntime
releases it while it runs, but a step's Python around the run, and the other threads'
work around it, still queue behind one another. In its own process the model has its
own interpreter, and a crash there (a broken provider, an out-of-memory kill) cannot
take the show down: the next step finds the process gone, says so, starts a new one in
the background, and the engine holds the pose (or keeps playing the forecast it has)
until it is back.

`ProcessRuntime` answers what the engine asks of a `FactRuntime` (config, styles,
vigour, `predict`). Each step sends the two input windows and the style and vigour over
a pipe into preallocated buffers and receives the forecast the same way: a few hundred
kilobytes, no pickling of arrays.
"""

from __future__ import annotations

import logging
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from livedance.errors import LivedanceError
from livedance.model.runtime import FactRuntime, check_features

log = logging.getLogger(__name__)

START_TIMEOUT_S = 60.0  # a cold start imports numpy and onnxruntime and loads the model
MAX_BATCH = 8  # a crew's dancers in one step (config.MAX_DANCERS)


class ModelUnavailable(LivedanceError):
    """The model process is gone or not back yet: no forecast this step (the show holds
    what it has; it is not the model's output that is wrong, so nothing is re-seeded)."""


def _serve(path: str, provider: str, threads: int, spin: bool, conn: Connection) -> None:
    """The model process: load the model, then answer steps until told to stop, or until
    the show is gone (its end of the pipe closed): quietly either way."""
    try:
        _answer(path, provider, threads, spin, conn)
    except (EOFError, OSError):  # the show closed the pipe mid-step (ended, or killed)
        pass
    finally:
        conn.close()


def _answer(path: str, provider: str, threads: int, spin: bool, conn: Connection) -> None:
    rt = FactRuntime(path, provider, threads=threads, spin=spin, check=False)
    cfg = rt.config
    # (flat: recv_bytes_into sizes a buffer by its first dimension)
    motion_buf = np.empty(MAX_BATCH * cfg.motion_frames * cfg.motion_dim, np.float32)
    audio_buf = np.empty(cfg.audio_frames * cfg.audio_dim, np.float32)
    audio = audio_buf.reshape(cfg.audio_frames, cfg.audio_dim)
    one = cfg.motion_frames * cfg.motion_dim
    conn.send(("ready", None))
    while True:
        try:
            head = conn.recv()
        except (EOFError, OSError):  # the show is gone
            return
        if head is None:
            return
        style, vigour, batch = head  # (a crew: a style and a vigour per dancer)
        conn.recv_bytes_into(motion_buf)
        conn.recv_bytes_into(audio_buf)
        try:
            if batch is None:
                if style is not None:
                    rt.set_style(style)
                if vigour is not None:
                    rt.set_vigour(vigour)
                motion = motion_buf[:one].reshape(cfg.motion_frames, cfg.motion_dim)
                pred = rt.predict(motion, audio)
            else:
                many = motion_buf[: batch * one].reshape(batch, cfg.motion_frames, -1)
                pred = rt.predict_many(many, audio, style, vigour)
            pred = np.ascontiguousarray(pred, np.float32)
        except Exception as exc:  # noqa: BLE001 - reported to the show, which degrades
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
            continue
        conn.send(("ok", None))
        conn.send_bytes(pred.data)


class ProcessRuntime:
    """A FactRuntime run in a child process, restarted when it dies."""

    own_process = True  # (the engine's stride tuner gives it more of a core)

    def __init__(
        self,
        path: str | Path,
        provider: str = "cpu",
        threads: int = 1,
        spin: bool = False,
        step_timeout_s: float = 5.0,
    ) -> None:
        # Loaded here too, checked as the engine would (a bad file fails at start, in this
        # process, with the file named), then given up: the child runs the steps.
        local = FactRuntime(path, provider, threads=threads, spin=spin)
        self.path, self.provider = local.path, local.provider
        self.provider_note, self.info = local.provider_note, local.info
        self._style_name, self._vigour = local.style, local.vigour
        del local
        self._args = (str(self.path), provider, threads, spin)
        self.step_timeout_s = step_timeout_s
        cfg = self.config
        self._out = np.empty(MAX_BATCH * cfg.n_pred * cfg.motion_dim, np.float32)  # (flat)
        self._proc: subprocess.Popen | None = None
        self._conn: Connection | None = None
        self._starting: threading.Thread | None = None
        self._spawning: subprocess.Popen | None = None  # a process not yet ready
        self._lock = threading.Lock()  # start/stop against the restarting thread
        self.restarts = 0
        self._closed = False
        self._start()
        if self._conn is None:
            raise LivedanceError(f"{self.path}: the model process did not start")

    # -- what the engine reads --
    @property
    def config(self):
        return self.info.config

    @property
    def styles(self) -> list[str]:
        return list(self.config.styles)

    @property
    def style(self) -> str | None:
        return self._style_name

    def set_style(self, name: str) -> None:
        FactRuntime.check_style(self.config, self.path, name)
        self._style_name = name

    @property
    def vigour(self) -> float | None:
        return self._vigour

    def set_vigour(self, z: float) -> None:
        if self._vigour is not None and np.isfinite(z):
            self._vigour = float(z)

    def check_features(self, fps: int, audio_dim: int = 35) -> None:
        check_features(self.config, self.path, fps, audio_dim)

    @property
    def alive(self) -> bool:
        p = self._proc
        return p is not None and p.poll() is None and self._conn is not None

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    # -- the step --
    def predict(self, motion: np.ndarray, audio: np.ndarray) -> np.ndarray:
        """One step, (motion_frames, 219) and (audio_frames, 35) -> (n_pred, 219); raises
        ModelUnavailable while the process is gone (a new one is starting)."""
        out = self._step((self._style_name, self._vigour, None), motion, audio, 1)
        return out.reshape(self.config.n_pred, self.config.motion_dim)

    def predict_many(
        self,
        motion: np.ndarray,
        audio: np.ndarray,
        styles: list[str] | None = None,
        vigours: list[float] | None = None,
    ) -> np.ndarray:
        """A crew's step (FactRuntime.predict_many) in the model's process."""
        b = len(motion)
        if not 1 <= b <= MAX_BATCH:
            raise LivedanceError(f"a crew step takes 1 to {MAX_BATCH} dancers, got {b}")
        names = [s or self._style_name for s in styles] if styles is not None else None
        if names is not None and self.config.styles:
            for n in names:
                if n is not None:
                    FactRuntime.check_style(self.config, self.path, n)
        head = (names, list(map(float, vigours)) if vigours is not None else None, b)
        out = self._step(head, motion, audio, b)
        return out.reshape(b, self.config.n_pred, self.config.motion_dim)

    def _step(self, head: tuple, motion: np.ndarray, audio: np.ndarray, b: int) -> np.ndarray:
        conn = self._conn
        if conn is None or not self.alive:
            self._lost("is not running")
        assert conn is not None
        n = b * self.config.n_pred * self.config.motion_dim
        try:
            conn.send(head)
            conn.send_bytes(np.ascontiguousarray(motion, np.float32).data)
            conn.send_bytes(np.ascontiguousarray(audio, np.float32).data)
            if not conn.poll(self.step_timeout_s):
                self._lost(f"did not answer within {self.step_timeout_s:g} s")
            kind, msg = conn.recv()
            if kind != "ok":
                raise LivedanceError(f"{self.path}: the model step failed ({msg})")
            conn.recv_bytes_into(self._out)
        except (EOFError, OSError):  # (a reset or broken pipe: the process is gone)
            self._lost("ended")
        return self._out[:n].copy()

    def _lost(self, why: str) -> None:
        with self._lock:
            starting = self._starting is not None and self._starting.is_alive()
            if not starting and not self._closed:
                self._conn = None
                self.restarts += 1
                log.warning("the model process %s: starting a new one; holding the pose", why)
                self._starting = threading.Thread(
                    target=self._start, name="livedance-model-restart", daemon=True
                )
                self._starting.start()
        raise ModelUnavailable(f"{self.path}: the model process {why}")

    def _start(self) -> None:
        # A fresh interpreter (`python -m livedance.model.process`), not multiprocessing's
        # spawn: that re-runs the caller's main module, which a user's script may not
        # guard; a fork would copy the show's threads' locks.
        old = self._proc
        if old is not None and old.poll() is None:
            old.kill()
        if old is not None:
            old.wait(1.0)
        ours, theirs = socket.socketpair()
        path, provider, threads, spin = self._args
        t0 = time.monotonic()
        # Its own session: a terminal's Ctrl-C (SIGINT to the whole foreground group) is
        # the show's to handle; the child ends when the show closes its pipe or is gone.
        with self._lock:
            if self._closed:
                ours.close()
                theirs.close()
                return
            proc = subprocess.Popen(
                [sys.executable, "-m", "livedance.model.process", str(theirs.fileno()), path,
                 provider, str(threads), str(int(spin))],
                pass_fds=[theirs.fileno()],
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )  # fmt: skip
            self._spawning = proc
        theirs.close()
        parent = Connection(ours.detach())
        ok = False
        try:
            if parent.poll(START_TIMEOUT_S):
                ok = parent.recv()[0] == "ready"
        except (EOFError, OSError):
            ok = False
        with self._lock:
            self._spawning = None
            closed = self._closed
            if ok and not closed:
                self._proc, self._conn = proc, parent
        if not ok or closed:
            proc.kill()
            proc.wait(5.0)  # (reaped: no zombie)
            parent.close()
            if not closed:
                log.warning("the model process did not start (%s)", self.path)
            return
        if self.restarts:
            log.warning("the model process is back after %.1f s", time.monotonic() - t0)

    def close(self) -> None:
        """End the model process (and one starting), reaped; safe to call twice."""
        with self._lock:
            self._closed = True
            conn, proc, spawning = self._conn, self._proc, self._spawning
            self._conn = None
        if spawning is not None and spawning.poll() is None:
            spawning.kill()  # (its starter thread then sees the pipe close, and reaps it)
        starting = self._starting
        if starting is not None and starting is not threading.current_thread():
            starting.join(5.0)
        if conn is not None:
            try:
                conn.send(None)
            except (OSError, BrokenPipeError):
                pass
            conn.close()
        if proc is not None:
            try:
                proc.wait(2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(1.0)

    def __enter__(self) -> ProcessRuntime:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_runtime(m, path: str | Path, live: bool = True):  # (ModelConfig, model file)
    """The runtime [model] asks for: in a process of its own (`process`) for a live show,
    or in this one (offline runs are one thread: a second process only adds its pipe)."""
    if m.process and live:
        return ProcessRuntime(path, m.provider, threads=m.threads, spin=m.spin)
    return FactRuntime(path, m.provider, threads=m.threads, spin=m.spin)


if __name__ == "__main__":  # the model process: fd path provider threads spin
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # (the show's Ctrl-C: it closes the pipe)
    fd, path, provider, threads, spin = sys.argv[1:6]
    _serve(path, provider, int(threads), spin == "1", Connection(int(fd)))
