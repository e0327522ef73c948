"""The capture process: the only place livedance touches PortAudio.

PortAudio can hang for good when its audio server dies mid-stream (a JACK stream's abort
never returns), and it only sees hot-plugged devices after re-initialising. So the
stream lives in a child process: its callback copies each block into a ring buffer in
shared memory; the parent reads it, and when the device is lost it kills this process
(which always works) and starts a fresh one to reopen the device by name.

Messages to the parent (over a pipe): ("devices", [...]), ("opened", info),
("error", text).
"""

from __future__ import annotations

import os
import signal
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from livedance.audio.ring import RingBuffer


def _devices(sd: Any) -> list[dict]:
    apis = sd.query_hostapis()
    default_in = sd.default.device[0]
    return [
        {
            "index": i,
            "name": d["name"],
            "hostapi": apis[d["hostapi"]]["name"],
            "channels": d["max_input_channels"],
            "default_rate": d["default_samplerate"],
            "default": i == default_in,
        }
        for i, d in enumerate(sd.query_devices())
        if d["max_input_channels"] > 0
    ]


def list_main(conn: Connection) -> None:
    try:
        import sounddevice as sd
    except OSError as exc:
        conn.send(("error", f"PortAudio library not found ({exc})"))
    else:
        conn.send(("devices", _devices(sd)))
    conn.close()
    os._exit(0)  # skip PortAudio's exit handler: it may hang with a dead audio server


def capture_main(
    conn: Connection,
    shm_name: str,
    capacity: int,
    channels: int,
    device_index: int,
    sample_rate: int,
    block_size: int,
) -> None:
    from multiprocessing import shared_memory

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when we stop
    shm = shared_memory.SharedMemory(name=shm_name)
    counter = np.ndarray((2,), dtype=np.int64, buffer=shm.buf, offset=0)
    buf = np.ndarray((capacity, channels), dtype=np.float32, buffer=shm.buf, offset=16)

    ring = RingBuffer(capacity, channels, buffer=buf, counter=counter[:1])
    try:
        import sounddevice as sd
    except OSError as exc:
        conn.send(("error", f"PortAudio library not found ({exc})"))
        os._exit(1)

    def callback(indata, frames, time_info, status) -> None:
        # Real-time thread: copy and return.
        if status.input_overflow:
            counter[1] += 1
        ring.write(indata)

    try:
        stream = sd.InputStream(
            device=device_index,
            channels=channels,
            samplerate=sample_rate,
            blocksize=block_size,
            dtype="float32",
            latency="low",
            callback=callback,
        )
        stream.start()
    except Exception as exc:  # noqa: BLE001 - PortAudio errors come in several types
        conn.send(("error", str(exc)))
        os._exit(1)
    conn.send(
        (
            "opened",
            {"latency": float(stream.latency), "name": sd.query_devices(device_index)["name"]},
        )
    )
    # Wait for the parent to ask us to stop (or to go away); then leave at once.
    try:
        conn.recv()
    except (EOFError, OSError):
        pass
    try:
        stream.abort()
    finally:
        os._exit(0)
