"""Pick an audio source from a user's spec: "demo[:GENRE]", "file:PATH" (or a path that
exists), or a device name / index."""

from __future__ import annotations

from pathlib import Path

from livedance.audio.demo import DemoSource
from livedance.audio.device import DeviceSource
from livedance.audio.filesource import FileSource
from livedance.audio.source import AudioSource
from livedance.errors import UsageError


def open_source(
    spec: str,
    sample_rate: int = 48000,
    realtime: bool = True,
    block_size: int = 256,
    channels: list[int] | None = None,
) -> AudioSource:
    spec = spec.strip()
    if spec == "demo" or spec.startswith("demo:"):
        genre = spec.split(":", 1)[1] if ":" in spec else "house"
        try:
            return DemoSource(genre, sample_rate=sample_rate, realtime=realtime)
        except ValueError as exc:
            raise UsageError(f"--input {spec}: {exc}") from None
    if spec.startswith("file:") or Path(spec).suffix and Path(spec).exists():
        path = spec[5:] if spec.startswith("file:") else spec
        return FileSource(path, sample_rate, realtime=realtime, channels=channels)

    return DeviceSource(spec or None, sample_rate, block_size, channels=channels)
