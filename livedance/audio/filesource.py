"""Audio files (WAV, FLAC, OGG, MP3, ...) decoded by soundfile, mixed to mono and
resampled to the engine rate by soxr, streamed in chunks. Real-time mode paces delivery
by the sample clock; as-fast-as-possible mode delivers the identical sample sequence."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from livedance.audio.source import AudioSource, Pacer
from livedance.errors import InputError

log = logging.getLogger(__name__)

CHUNK_SECONDS = 0.5


def unreadable_audio(path: str | Path, exc: Exception) -> InputError:
    """The error for a file libsndfile cannot open: what it says, short, without its own
    prefix, and never "File does not exist" for a file that does (libsndfile says that of
    data it takes for a broken MP3)."""
    path = Path(path)
    reason = str(getattr(exc, "error_string", "") or exc).strip()
    reason = reason.removeprefix(f"Error opening {str(path)!r}: ")
    if "does not exist" in reason and path.is_file():
        reason = "unrecognised or damaged data"
    return InputError(f"{path}: not a readable audio file ({reason[:200]})")


def open_sound_file(path: str | Path):
    """A soundfile.SoundFile, or an InputError naming the file and what is wrong."""
    import soundfile as sf

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    try:
        f = sf.SoundFile(str(path))
    except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
        raise unreadable_audio(path, exc) from None
    if f.samplerate < 4000 or f.samplerate > 768000 or f.channels <= 0:
        f.close()
        raise InputError(
            f"{path}: bad header ({f.samplerate} Hz, {f.channels} channels; "
            "expected 4 kHz-768 kHz and at least one channel)"
        )
    if f.frames == 0:
        f.close()
        raise InputError(f"{path}: holds no audio (0 frames)")
    return f


class FileSource(AudioSource):
    def __init__(
        self,
        path: str | Path,
        sample_rate: int = 48000,
        realtime: bool = False,
        channels: list[int] | None = None,
        loop: bool = False,
    ) -> None:
        super().__init__(sample_rate, name=f"file:{path}")
        self.path = Path(path)
        self.realtime = realtime
        self.loop = loop
        self._file = open_sound_file(self.path)
        self.file_rate = self._file.samplerate
        self.file_channels = self._file.channels
        if channels:
            bad = [c for c in channels if not 1 <= c <= self.file_channels]
            if bad:
                raise InputError(
                    f"{self.path}: channel {bad[0]} does not exist "
                    f"(the file has {self.file_channels})"
                )
        self._select = [c - 1 for c in channels] if channels else None
        self._resampler = self._new_resampler()
        self._pending = np.zeros(0, dtype=np.float32)
        self._eof = False
        self._pacer = Pacer(sample_rate)
        self.truncated_at: float | None = None  # seconds, when decoding stopped early

    def _new_resampler(self):
        if self.file_rate == self.sample_rate:
            return None
        import soxr

        return soxr.ResampleStream(
            self.file_rate, self.sample_rate, 1, dtype="float32", quality="VHQ"
        )

    @property
    def duration(self) -> float:
        return self._file.frames / self.file_rate

    def stop(self) -> None:
        super().stop()
        self._file.close()

    def _decode_chunk(self) -> np.ndarray:
        n = int(self.file_rate * CHUNK_SECONDS)
        try:
            data = self._file.read(n, dtype="float32", always_2d=True)
        except Exception as exc:  # noqa: BLE001 - libsndfile reports damage mid-stream in several ways
            self.truncated_at = self._file.tell() / self.file_rate if not self._file.closed else 0
            msg = f"{self.path}: decoding stopped at {self.truncated_at:.2f} s ({exc})"
            log.warning(msg)
            self._status.message = msg
            data = np.zeros((0, self.file_channels), dtype=np.float32)
        if data.shape[0] < n and self.loop and data.shape[0] > 0:
            self._file.seek(0)
        elif data.shape[0] == 0 and not self.loop:
            self._eof = True
        mono = data[:, self._select].mean(axis=1) if self._select else data.mean(axis=1)
        mono = np.nan_to_num(mono, nan=0.0, posinf=0.0, neginf=0.0)
        if self._resampler is not None:
            mono = self._resampler.resample_chunk(mono, last=self._eof)
        return mono.astype(np.float32, copy=False)

    def _next(self, out: np.ndarray, timeout: float | None) -> bool:
        n = out.shape[0]
        while self._pending.shape[0] < n and not self._eof:
            self._pending = np.concatenate([self._pending, self._decode_chunk()])
        if self._pending.shape[0] == 0:
            return False
        k = min(n, self._pending.shape[0])
        out[:k] = self._pending[:k]
        out[k:] = 0.0  # the last partial hop is padded with silence
        self._pending = self._pending[k:]
        if self.realtime:
            self._pacer.wait_until(self.position + n)
        return True


def read_audio(path: str | Path, sample_rate: int = 48000) -> np.ndarray:
    """A whole file as mono float32 at `sample_rate` (the same samples FileSource streams)."""
    src = FileSource(path, sample_rate)
    chunks = []
    hop = sample_rate // 10
    with src:
        while (block := src.read(hop)) is not None:
            chunks.append(block.copy())
    return np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.float32)
