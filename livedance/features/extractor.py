"""FACT's 35-dim music features, computed causally one hop (1/60 s) at a time.

Frame layout: [0] onset envelope, [1:21] MFCC, [21:33] chroma, [33] onset peak (one-hot),
[34] beat (one-hot). Frame t uses audio up to the end of hop t only. The same class
computes training features offline (`extract_features`), so training and live inputs
are the same numbers. The recipe and its differences from the paper's librosa recipe are
in docs/features.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from livedance.audio.filesource import FileSource
from livedance.features.bars import BarTracker
from livedance.features.beats import BeatState, BeatTracker
from livedance.features.phrases import Phrase, PhraseTracker
from livedance.features.spectral import N_MFCC, SpectralFrontEnd
from livedance.features.window import RollingWindow

FEATURE_DIM = 35
ENVELOPE = slice(0, 1)
MFCC = slice(1, 1 + N_MFCC)
CHROMA = slice(21, 33)
ONSET_PEAK = 33
BEAT = 34

CHROMA_SMOOTHING = 0.2  # one-pole smoothing per frame (time constant ~75 ms at 60 fps)
ONSET_MIN_GAP_S = 0.05
ONSET_THRESHOLD = 1.5  # standard deviations above the running mean


@dataclass
class FrameInfo:
    """What else a frame carries besides the 35 features (for events and the engine)."""

    index: int = -1
    time: float = 0.0  # audio-clock seconds at the end of the frame
    rms: float = 0.0
    onset: bool = False
    onset_time: float = 0.0
    phrase: Phrase | None = None  # a phrase started on the last downbeat (set 2 beats late)


class FeatureExtractor:
    def __init__(
        self,
        sample_rate: int = 48000,
        fps: int = 60,
        window_frames: int = 240,
        tempo_min: float = 70.0,
        tempo_max: float = 180.0,
        phrase_bars: int = 8,
    ) -> None:
        if sample_rate % fps:
            raise ValueError(f"sample rate {sample_rate} is not a multiple of fps {fps}")
        self.sample_rate = sample_rate
        self.fps = fps
        self.hop = sample_rate // fps
        self.front = SpectralFrontEnd(sample_rate, self.hop)
        # Onset functions peak about half a window after the onset itself.
        delay = self.front.win / 2 / sample_rate
        self.delay_s = delay
        self.tracker = BeatTracker(fps, tempo_min, tempo_max, delay_s=delay)
        self.bars = BarTracker(fps)
        self.phrases = PhraseTracker(phrase_bars)
        self._relocks = 0
        self.window = RollingWindow(window_frames, FEATURE_DIM)
        self.frame = np.zeros(FEATURE_DIM, dtype=np.float32)
        self.info = FrameInfo()
        self._chroma = np.zeros(12, dtype=np.float32)
        self._env_prev = (0.0, 0.0)  # onset envelope at t-1, t-2
        self._env_mean = 0.0
        self._env_var = 1e-6
        self._last_onset = -np.inf

    @property
    def beat(self) -> BeatState:
        return self.tracker.state

    def process(self, hop: np.ndarray) -> np.ndarray:
        """Consume exactly one hop of mono float32 samples; return the new 35-dim frame
        (a buffer reused by the next call; the rolling window holds copies)."""
        fe = self.front
        fe.process(hop)
        info = self.info
        info.index += 1
        info.time = (info.index + 1) * self.hop / self.sample_rate
        info.rms = fe.rms
        env = fe.onset
        self._chroma += CHROMA_SMOOTHING * (fe.chroma_raw - self._chroma)
        top = float(self._chroma.max())
        f = self.frame
        f[0] = env
        f[MFCC] = fe.mfcc
        f[CHROMA] = self._chroma / top if top > 1e-10 else 0.0
        # Onset peak: the previous frame was a local maximum well above the running level.
        prev, prev2 = self._env_prev
        thresh = self._env_mean + ONSET_THRESHOLD * np.sqrt(self._env_var)
        onset = (
            prev > prev2
            and prev >= env
            and prev > thresh
            and info.time - self._last_onset >= ONSET_MIN_GAP_S
        )
        if onset:
            self._last_onset = info.time
            info.onset_time = info.time - 1.0 / self.fps - self.delay_s
        info.onset = bool(onset)
        d = env - self._env_mean
        self._env_mean += 0.02 * d
        self._env_var += 0.02 * (d * d - self._env_var)
        self._env_prev = (env, prev)
        f[ONSET_PEAK] = 1.0 if onset else 0.0
        st = self.tracker.step(env, fe.onset_low, fe.onset_mid, info.time)
        bars = self.bars
        if self.tracker.relocks != self._relocks:
            self._relocks = self.tracker.relocks
            bars.reset()
            self.phrases.reset()
        bars.frame(fe.chroma_raw, fe.onset_low, fe.onset_mid, self.tracker.period)
        self.phrases.frame(fe.rms, fe.onset_low, fe.onset_mid, fe.chroma_raw, fe.mfcc)
        st.downbeat = False
        info.phrase = None
        if st.beat:
            st.beat_in_bar = bars.beat(st.beat_index)
            st.bar_beats = bars.meter
            st.downbeat = st.beat_in_bar == 1
            info.phrase = self.phrases.beat(st.beat_in_bar)
        f[BEAT] = 1.0 if st.beat else 0.0
        self.window.push(f)
        return f


def extract_features(
    path: str | Path,
    sample_rate: int = 48000,
    fps: int = 60,
    tempo_min: float = 70.0,
    tempo_max: float = 180.0,
) -> np.ndarray:
    """Offline: the (T, 35) features of a whole file, by the streaming code."""

    ex = FeatureExtractor(sample_rate, fps, tempo_min=tempo_min, tempo_max=tempo_max)
    frames = []
    with FileSource(path, sample_rate) as src:
        while (hop := src.read(ex.hop)) is not None:
            frames.append(ex.process(hop).copy())
    return np.array(frames, dtype=np.float32).reshape(-1, FEATURE_DIM)


@dataclass
class BeatReport:
    tempo_bpm: float
    beats: list[float]
    onsets: list[float]
    downbeats: list[float] = field(default_factory=list)
    beats_in_bar: list[int] = field(default_factory=list)  # per beat: 1..meter, 0 unknown
    tempo_locks: int = 0  # the first tempo lock and every re-lock after it
    # phrase starts: (the downbeat's time, a section change, confidence), each reported
    # one beat after that downbeat
    phrases: list[tuple[float, bool, float]] = field(default_factory=list)


def track_audio(
    samples: np.ndarray,
    sample_rate: int = 48000,
    fps: int = 60,
    tempo_min: float = 70.0,
    tempo_max: float = 180.0,
) -> BeatReport:
    """Run the streaming tracker over samples as if live; beat and onset times in s."""
    ex = FeatureExtractor(sample_rate, fps, tempo_min=tempo_min, tempo_max=tempo_max)
    hop = ex.hop
    n = samples.shape[0] // hop

    def hops():
        buf = np.zeros(hop, dtype=np.float32)
        for i in range(n + (1 if samples.shape[0] % hop else 0)):
            chunk = samples[i * hop : (i + 1) * hop]
            buf[: chunk.shape[0]] = chunk
            buf[chunk.shape[0] :] = 0.0
            yield buf

    return _track(ex, hops())


def track_file(
    path: str | Path,
    sample_rate: int = 48000,
    fps: int = 60,
    tempo_min: float = 70.0,
    tempo_max: float = 180.0,
) -> BeatReport:
    """`track_audio` over a file, streamed: memory stays flat in the file's length."""

    ex = FeatureExtractor(sample_rate, fps, tempo_min=tempo_min, tempo_max=tempo_max)

    def hops():
        with FileSource(path, sample_rate) as src:
            while (hop := src.read(ex.hop)) is not None:
                yield hop

    return _track(ex, hops())


def _track(ex: FeatureExtractor, hops) -> BeatReport:
    beats, onsets, downbeats, positions, phrases = [], [], [], [], []
    last_down = 0.0
    for hop in hops:
        ex.process(hop)
        st = ex.beat
        ph = ex.info.phrase
        if ph is not None:
            phrases.append((last_down, ph.section, ph.confidence))
        if st.beat:
            beats.append(st.beat_time)
            positions.append(st.beat_in_bar)
            if st.downbeat:
                downbeats.append(st.beat_time)
                last_down = st.beat_time
        if ex.info.onset:
            onsets.append(ex.info.onset_time)
    return BeatReport(ex.beat.bpm, beats, onsets, downbeats, positions, ex.tracker.relocks, phrases)
