"""Live audio input: device by name or index, channel selection with a mono downmix, and
recovery when the device goes away.

PortAudio runs in a capture process (`livedance.audio.capture`): its callback only copies
each block into a ring buffer in shared memory. This process never loads PortAudio, so a
PortAudio hang (it happens when an audio server dies) cannot freeze the show. The reader
mixes the chosen channels to mono. If the stream stops delivering, or the capture process
dies, the reader goes on with silence paced by the wall clock, says so in `status()`,
kills the capture process and starts fresh ones until the same device (by name) opens
again.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import subprocess
import threading
import time
from dataclasses import dataclass
from multiprocessing import shared_memory
from typing import Any

import numpy as np

from livedance.audio import capture
from livedance.audio.ring import RingBuffer
from livedance.audio.source import AudioSource, Pacer
from livedance.errors import LivedanceError

log = logging.getLogger(__name__)
_CTX = mp.get_context("spawn")  # a clean interpreter: no inherited threads or audio state


class DeviceError(LivedanceError):
    """An audio device could not be found or opened; the message lists what exists."""


@dataclass
class InputDevice:
    index: int
    name: str
    hostapi: str
    channels: int
    default_rate: float
    default: bool = False


def _ask_child(target, args: tuple, timeout: float) -> tuple[str, Any]:
    parent, child = _CTX.Pipe()
    proc = _CTX.Process(target=getattr(capture, target), args=(child, *args), daemon=True)
    proc.start()
    child.close()
    try:
        if parent.poll(timeout):
            return parent.recv()
        return ("error", f"the audio system did not answer within {timeout:g} s")
    except EOFError:
        return ("error", "the audio capture process ended without answering")
    finally:
        parent.close()
        proc.join(0.5)
        if proc.is_alive():
            proc.kill()


def list_input_devices(timeout: float = 10.0) -> list[InputDevice]:
    kind, payload = _ask_child("list_main", (), timeout)
    if kind != "devices":
        raise DeviceError(
            f"cannot list audio devices: {payload}; install PortAudio "
            "(Debian/Ubuntu: apt install libportaudio2) or use a file or the "
            "demo source"
        )
    return [InputDevice(**d) for d in payload]


def device_list_text(devices: list[InputDevice]) -> str:
    if not devices:
        return "no audio input devices are present"
    return "input devices: " + "; ".join(
        f"[{d.index}] {d.name} ({d.hostapi}, {d.channels} ch)" for d in devices
    )


def find_input_device(
    spec: str | int | None, devices: list[InputDevice] | None = None
) -> InputDevice:
    """The input device named by `spec`: an index, a case-insensitive name substring, or
    None/"" for the system default."""
    devices = list_input_devices() if devices is None else devices
    if spec is None or spec == "":
        for d in devices:
            if d.default:
                return d
        if devices:
            return devices[0]
        raise DeviceError(device_list_text(devices))
    if isinstance(spec, int) or str(spec).strip().isdigit():
        idx = int(spec)
        for d in devices:
            if d.index == idx:
                return d
        raise DeviceError(f"no input device with index {idx}; " + device_list_text(devices))
    want = str(spec).lower()
    exact = [d for d in devices if d.name.lower() == want]
    matches = exact or [d for d in devices if want in d.name.lower()]
    if not matches:
        raise DeviceError(f"no input device matches {spec!r}; " + device_list_text(devices))
    return matches[0]


class _Capture:
    """One capture process and its shared-memory ring."""

    def __init__(
        self, dev: InputDevice, channels: int, sample_rate: int, block_size: int, capacity: int
    ) -> None:
        self.shm = shared_memory.SharedMemory(create=True, size=16 + capacity * channels * 4)
        counter = np.ndarray((2,), dtype=np.int64, buffer=self.shm.buf, offset=0)
        counter[:] = 0
        buf = np.ndarray((capacity, channels), dtype=np.float32, buffer=self.shm.buf, offset=16)
        self.counter = counter
        self.ring = RingBuffer(capacity, channels, buffer=buf, counter=counter[:1])
        self.conn, child = _CTX.Pipe()
        self.proc = _CTX.Process(
            target=capture.capture_main,
            daemon=True,
            args=(child, self.shm.name, capacity, channels, dev.index, sample_rate, block_size),
            name="livedance-capture",
        )
        self.proc.start()
        child.close()

    def wait_opened(self, timeout: float) -> dict:
        try:
            if not self.conn.poll(timeout):
                raise DeviceError(f"the device did not open within {timeout:g} s")
            kind, payload = self.conn.recv()
        except (EOFError, OSError):
            raise DeviceError("the capture process ended while opening the device") from None
        if kind != "opened":
            raise DeviceError(str(payload))
        return payload

    @property
    def overflows(self) -> int:
        return int(self.counter[1])

    def close(self, timeout: float = 1.0) -> None:
        try:
            self.conn.send("stop")
        except (OSError, ValueError):
            pass
        self.proc.join(timeout)
        if self.proc.is_alive():  # PortAudio hung: this always works
            self.proc.kill()
            self.proc.join(timeout)
        self.conn.close()
        # Views into the segment must go before it can be closed.
        self.ring = None  # type: ignore[assignment]
        self.counter = None  # type: ignore[assignment]
        try:
            self.shm.close()
        except BufferError:
            pass
        self.shm.unlink()


class DeviceSource(AudioSource):
    def __init__(
        self,
        device: str | int | None = None,
        sample_rate: int = 48000,
        block_size: int = 256,
        channels: list[int] | None = None,
        buffer_seconds: float = 2.0,
        loss_timeout: float = 0.5,
        reopen_interval: float = 1.0,
        open_timeout: float = 10.0,
    ) -> None:
        label = "default" if device in (None, "") else device
        super().__init__(sample_rate, name=f"device:{label}")
        self.spec = device
        self.block_size = block_size
        self.channels = list(channels or [])
        self.capacity = int(buffer_seconds * sample_rate)
        self.loss_timeout = loss_timeout
        self.reopen_interval = reopen_interval
        self.open_timeout = open_timeout
        self.device: InputDevice | None = None
        self._cap: _Capture | None = None
        self._tmp = np.zeros((0, 1), dtype=np.float32)
        self._last_data = 0.0
        self._lost_pacer: Pacer | None = None
        self._lost_at_pos = 0
        self._reopener: threading.Thread | None = None
        self._pending: _Capture | None = None  # a reopened capture, handed to the reader
        self._stop = threading.Event()
        self.reopen_count = 0
        self._overrun_base = (0, 0)
        self.latency_s = 0.0  # input latency: PortAudio's figure plus one block

    @property
    def input_overflows(self) -> int:
        return self._cap.overflows if self._cap is not None else 0

    def _open(self) -> _Capture:
        dev = find_input_device(self.spec)
        n_ch = max(self.channels) if self.channels else dev.channels
        if n_ch > dev.channels:
            raise DeviceError(
                f"device {dev.name!r} has {dev.channels} input channels; "
                f"channel {n_ch} was asked for"
            )
        cap = _Capture(dev, n_ch, self.sample_rate, self.block_size, self.capacity)
        try:
            info = cap.wait_opened(self.open_timeout)
        except DeviceError as exc:
            cap.close()
            raise DeviceError(
                f"cannot open input device {dev.name!r} at {self.sample_rate} Hz: "
                f"{exc} (its default rate is {dev.default_rate:g} Hz)"
            ) from None
        self.device = dev
        # What PortAudio reports (JACK's dummy driver says 0) plus one block of buffering.
        self.latency_s = float(info["latency"]) + self.block_size / self.sample_rate
        return cap

    def _install(self, cap: _Capture) -> None:
        self._cap = cap
        # Overrun counts carry across reopened captures (each has a fresh ring).
        self._overrun_base = (self._status.overruns, self._status.overrun_frames)
        self._tmp = np.zeros((0, cap.ring.channels), dtype=np.float32)
        self._last_data = time.monotonic()
        self._status.name = f"device:{self.device.name if self.device else self.spec}"

    def start(self) -> None:
        self._stop.clear()
        self._install(self._open())
        super().start()

    def stop(self) -> None:
        self._stop.set()
        super().stop()
        if self._reopener is not None:
            self._reopener.join(timeout=self.open_timeout + 2)
        for cap in (self._cap, self._pending):
            if cap is not None:
                cap.close()
        self._cap = self._pending = None

    def _mark_lost(self, why: str) -> None:
        st = self._status
        st.lost = True
        st.message = f"input {st.name} lost ({why}); delivering silence and reopening it by name"
        log.warning(st.message)
        if self._cap is not None:
            self._cap.close(timeout=0.2)
            self._cap = None
        self._lost_pacer = Pacer(self.sample_rate)
        self._lost_at_pos = self.position
        if self._reopener is None or not self._reopener.is_alive():
            self._reopener = threading.Thread(
                target=self._reopen_loop, daemon=True, name="livedance-audio-reopen"
            )
            self._reopener.start()

    def _reopen_loop(self) -> None:
        while not self._stop.wait(self.reopen_interval):
            try:
                cap = self._open()
            except DeviceError as exc:
                log.debug("reopen failed: %s", exc)
                continue
            if self._stop.is_set():
                cap.close()
                return
            self._pending = cap  # the reader installs it (one owner for the ring)
            return

    def _next(self, out: np.ndarray, timeout: float | None) -> bool:
        n = out.shape[0]
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            if not self._status.running:
                return False
            if self._pending is not None:
                self._install(self._pending)
                self._pending = None
                self.reopen_count += 1
                st = self._status
                st.lost = False
                st.message = f"input {st.name} reopened"
                log.warning(st.message)
            cap = self._cap
            if cap is None:  # lost: silence at the pace of the wall clock
                if self._lost_pacer is not None:
                    self._lost_pacer.wait_until(self.position - self._lost_at_pos + n)
                if self._pending is not None:
                    continue
                out[:] = 0.0
                return True
            if self._tmp.shape[0] != n:
                self._tmp = np.zeros((n, cap.ring.channels), dtype=np.float32)
            if cap.ring.read_into(self._tmp):
                self._last_data = time.monotonic()
                tmp = self._tmp
                if self.channels:
                    np.mean(tmp[:, [c - 1 for c in self.channels]], axis=1, out=out)
                else:
                    np.mean(tmp, axis=1, out=out)
                st = self._status
                st.overruns = self._overrun_base[0] + cap.ring.overruns
                st.overrun_frames = self._overrun_base[1] + cap.ring.overrun_frames
                return True
            now = time.monotonic()
            if not cap.proc.is_alive():
                self._mark_lost("the capture process ended")
            elif now - self._last_data > self.loss_timeout:
                self._mark_lost(f"no audio for {now - self._last_data:.1f} s")
            elif deadline is not None and now > deadline:
                out[:] = 0.0
                return True
            else:
                time.sleep(0.001)


def jack_server_running(server: str) -> bool:
    """Whether the JACK server named `server` runs (asked with jack_wait; False where JACK's
    tools are not installed)."""
    env = dict(os.environ, JACK_DEFAULT_SERVER=server)
    try:
        out = subprocess.run(
            ["jack_wait", "-c"], env=env, capture_output=True, text=True, timeout=5
        ).stdout
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.strip() == "running"  # it exits 0 and prints "not running" otherwise
