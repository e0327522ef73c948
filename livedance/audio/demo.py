"""The demo music generator: procedural dance music that needs no file and knows its beats.

A track is a sequence of bars in 4/4 (16 sixteenth-note steps each). Each genre gives step
patterns for kick, snare/clap, closed and open hats, bass and chord stabs, a tempo range
and a swing amount. The arrangement runs in 8-bar phrases: intro (no kick), main
sections, a breakdown with no drums (chords only) every few phrases, snare fills on the
last beat of a phrase. Tempo may ramp from bar to bar. Everything is drawn from a seeded
generator, so a (genre, seed) pair always gives the same audio and the same beat times.

`DemoTrack.render(seconds)` gives a whole clip with its beat times; `DemoSource` streams an
endless track through the AudioSource interface (the default input of `livedance demo`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from livedance.audio.source import AudioSource, Pacer


def _steps(s: str) -> np.ndarray:
    """A 16-step pattern string: '.' rest, digits 1-9 velocity tenths, 'x' full velocity."""
    s = s.replace(" ", "")
    assert len(s) == 16, s
    return np.array([0.0 if c == "." else 1.0 if c == "x" else int(c) / 10 for c in s])


@dataclass(frozen=True)
class Genre:
    name: str
    bpm: tuple[float, float]
    kick: str
    snare: str
    hat: str
    open_hat: str
    bass: str
    stab: str = "................"
    swing: float = 0.0  # delay of odd 16ths, as a fraction of a 16th
    humanize_ms: float = 0.0  # timing jitter of every hit (live-played drums)
    clap: bool = False  # a clap instead of a snare


GENRES: dict[str, Genre] = {
    g.name: g
    for g in (
        Genre(
            "house",
            (120, 128),
            "x...x...x...x...",
            "....x.......x...",
            "4.4.4.4.4.4.4.4.",
            "..7...7...7...7.",
            "..8...8...8...8.",
            clap=True,
        ),
        Genre(
            "swung_house",
            (118, 124),
            "x...x...x...x...",
            "....x.......x...",
            "3.53.53.53.53.5.",
            "..9...9...9...9.",
            "..9..7..9..7..9.",
            swing=0.33,
            clap=True,
        ),
        Genre(
            "techno",
            (126, 138),
            "x...x...x...x...",
            "....x.......x...",
            "5555555555555555",
            "..6...6...6...6.",
            ".67..67..67..67.",
        ),
        Genre(
            "boom_bap",
            (84, 96),
            "x......x..x.....",
            "....x.......x...",
            "6.4.6.4.6.4.6.4.",
            "................",
            "x......7..8.....",
            "x.......5.......",
            swing=0.3,
        ),
        Genre(
            "breakbeat",
            (128, 140),
            "x.x.......xx....",
            "....x..5.5..x..5",
            "6666666666666666",
            "................",
            "x.x.......x.....",
            swing=0.1,
        ),
        Genre(
            "funk",
            (96, 112),
            "x.....x...x.....",
            "....x..4.4..x.4.",
            "5354535453545354",
            "................",
            "x..6..x...8...6.",
            "....7.......7...",
            swing=0.15,
        ),
        Genre(
            "disco",
            (110, 124),
            "x...x...x...x...",
            "....x.......x...",
            "5.5.5.5.5.5.5.5.",
            "..8...8...8...8.",
            "x.8.x.8.x.8.x.8.",
        ),
        Genre(
            "live_drums",
            (92, 120),
            "x.......x.x.....",
            "....x.......x..3",
            "6464646464646464",
            "..............6.",
            "x.......x.x.....",
            humanize_ms=9.0,
        ),
    )
}

# Minor-key progressions as semitone offsets of chord roots from the key root.
_PROGRESSIONS = ((0, 8, 3, 10), (0, 5, 8, 7), (0, 3, 8, 10), (0, 10, 8, 7))


@dataclass
class TrackPlan:
    """The bar-by-bar plan of a track: tempo and section of each bar."""

    genre: Genre
    key: int  # MIDI note of the key root (bass octave)
    progression: tuple[int, ...]
    bars: list[tuple[float, str]] = field(default_factory=list)  # (bpm, section)


class DemoTrack:
    """A deterministic procedural track. `bpm` fixes the tempo (else drawn from the genre's
    range); `bpm_end` ramps linearly to it over `ramp_bars`; `breakdowns` adds drumless
    8-bar sections; `sample_rate` is the output rate."""

    def __init__(
        self,
        genre: str = "house",
        seed: int = 0,
        bpm: float | None = None,
        bpm_end: float | None = None,
        ramp_bars: int = 32,
        breakdowns: bool = True,
        sample_rate: int = 48000,
        intro: bool = True,
    ) -> None:
        if genre not in GENRES:
            raise ValueError(f"unknown demo genre {genre!r}; genres: {', '.join(GENRES)}")
        self.genre = GENRES[genre]
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.sample_rate = sample_rate
        lo, hi = self.genre.bpm
        self.bpm = float(bpm) if bpm is not None else float(self.rng.uniform(lo, hi))
        self.bpm_end = bpm_end
        self.ramp_bars = ramp_bars
        self.breakdowns = breakdowns
        self.intro = intro
        self.key = int(self.rng.integers(33, 41))  # A1..E2
        self.progression = _PROGRESSIONS[int(self.rng.integers(len(_PROGRESSIONS)))]
        self._bar = 0
        self._time = 0.0  # start of the next bar (s)
        self._tail = np.zeros(0, dtype=np.float32)
        self._crash_next = False
        self.beats: list[float] = []  # quarter-note times (s) of everything rendered
        self.downbeats: list[float] = []

    # -- arrangement --
    def bar_bpm(self, bar: int) -> float:
        if self.bpm_end is None:
            return self.bpm
        f = min(bar / max(self.ramp_bars, 1), 1.0)
        return self.bpm + (self.bpm_end - self.bpm) * f

    def section(self, bar: int) -> str:
        phrase = bar // 8
        if self.intro and phrase == 0:
            return "intro"
        if self.breakdowns and phrase % 4 == 3:
            return "breakdown"
        return "main"

    # -- synthesis --
    def _render_bar(self) -> tuple[np.ndarray, float]:
        g, sr, rng = self.genre, self.sample_rate, self.rng
        bar = self._bar
        bpm = self.bar_bpm(bar)
        step = 60.0 / bpm / 4
        bar_len = 16 * step
        section = self.section(bar)
        fill = (bar % 8 == 7) and section == "main"
        n = int(np.ceil((bar_len + 1.5) * sr))
        out = np.zeros(n, dtype=np.float64)
        t0 = self._time

        def when(i: int) -> float:
            t = i * step + (g.swing * step if i % 2 else 0.0)
            if g.humanize_ms:
                t += rng.normal(0, g.humanize_ms / 1000)
            return max(t, 0.0)

        def add(sig: np.ndarray, t: float, vel: float) -> None:
            start = int(round(t * sr))
            end = min(start + sig.shape[0], n)
            if start < n:
                out[start:end] += vel * sig[: end - start]

        kick = _steps(g.kick)
        snare = _steps(g.snare)
        hat, ohat = _steps(g.hat), _steps(g.open_hat)
        bass, stab = _steps(g.bass), _steps(g.stab)
        if fill:  # the last beat of a phrase: a snare roll
            snare = snare.copy()
            snare[12:] = np.maximum(snare[12:], [0.5, 0.6, 0.75, 0.9])
        drums = section != "breakdown"
        chord_root = self.key + self.progression[bar % len(self.progression)]
        for i in range(16):
            t = when(i)
            vj = 1.0 + rng.normal(0, 0.06)
            if drums and section != "intro" and kick[i]:
                add(_kick(sr, rng), t, 0.9 * kick[i] * vj)
            if drums and snare[i] and (section != "intro" or i in (4, 12)):
                add(
                    _clap(sr, rng) if g.clap and not fill else _snare(sr, rng),
                    t,
                    0.55 * snare[i] * vj,
                )
            if drums and hat[i]:
                add(_hat(sr, rng, 0.035), t, 0.22 * hat[i] * vj)
            if drums and ohat[i]:
                add(_hat(sr, rng, 0.22), t, 0.25 * ohat[i] * vj)
            if section != "intro" and bass[i] and (drums or i == 0):
                add(_bass(sr, chord_root, step * 1.6), t, 0.45 * bass[i])
            if stab[i]:
                add(_chord(sr, chord_root + 24, step * 2, bright=True), t, 0.12 * stab[i])
        if bar % 2 == 0 or section == "breakdown":  # sustained pad, one per bar or two
            pad_len = bar_len * (1 if section == "breakdown" else 2)
            add(
                _chord(sr, chord_root + 24, pad_len, bright=False),
                0.0,
                0.14 if section == "breakdown" else 0.07,
            )
        if self._crash_next and bar % 8 == 0:  # a crash on the downbeat after a fill
            add(_hat(sr, rng, 1.2), 0.0, 0.2)
        self._crash_next = fill
        for q in range(4):
            self.beats.append(t0 + q * 4 * step)
        self.downbeats.append(t0)
        self._bar += 1
        self._time += bar_len
        return out, bar_len

    def next_samples(self) -> np.ndarray:
        """The samples of the next bar (its decay tails carry into the following bar)."""
        out, bar_len = self._render_bar()
        start = int(round((self._time - bar_len) * self.sample_rate))
        end = int(round(self._time * self.sample_rate))
        length = end - start
        tail = self._tail
        out[: tail.shape[0]] += tail[: out.shape[0]]
        self._tail = out[length:].astype(np.float32)
        bar = out[:length]
        # Soft saturation keeps peaks under full scale; a faint noise floor stands in for
        # the analogue noise real recordings have (exact zeros give no onsets).
        bar = np.tanh(bar * 0.9) + self.rng.normal(0, 1e-4, length)
        return bar.astype(np.float32)

    def render(self, seconds: float) -> tuple[np.ndarray, np.ndarray]:
        """A clip of `seconds` from the start: (samples, beat times in seconds)."""
        n = int(round(seconds * self.sample_rate))
        chunks, total = [], 0
        while total < n:
            chunk = self.next_samples()
            chunks.append(chunk)
            total += chunk.shape[0]
        audio = np.concatenate(chunks)[:n]
        beats = np.array([b for b in self.beats if b < seconds])
        return audio, beats


def _env(sr: int, dur: float, decay: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(dur * sr)) / sr
    return t, np.exp(-t / decay)


def _kick(sr: int, rng: np.random.Generator) -> np.ndarray:
    t, amp = _env(sr, 0.45, 0.12)
    freq = 48 + 110 * np.exp(-t / 0.035)
    phase = 2 * np.pi * np.cumsum(freq) / sr
    click = rng.normal(0, 1, t.shape[0]) * np.exp(-t / 0.004) * 0.3
    return np.sin(phase) * amp + click


def _snare(sr: int, rng: np.random.Generator) -> np.ndarray:
    t, amp = _env(sr, 0.3, 0.07)
    noise = np.diff(rng.normal(0, 1, t.shape[0] + 1)) * 0.6
    return (noise + 0.5 * np.sin(2 * np.pi * 185 * t)) * amp


def _clap(sr: int, rng: np.random.Generator) -> np.ndarray:
    t = np.arange(int(0.3 * sr)) / sr
    bursts = sum(np.exp(-np.maximum(t - d, 0) / 0.008) * (t >= d) for d in (0, 0.01, 0.02))
    body = np.exp(-t / 0.08)
    noise = np.diff(rng.normal(0, 1, t.shape[0] + 1))
    return noise * (0.5 * bursts + 0.4 * body) * 0.8


def _hat(sr: int, rng: np.random.Generator, decay: float) -> np.ndarray:
    t, amp = _env(sr, min(decay * 5, 1.5), decay)
    noise = rng.normal(0, 1, t.shape[0] + 2)
    bright = noise[2:] - 2 * noise[1:-1] + noise[:-2]  # second difference: high-passed
    return bright * amp * 0.35


def _midi_hz(note: float) -> float:
    return 440.0 * 2 ** ((note - 69) / 12)


def _bass(sr: int, note: int, dur: float) -> np.ndarray:
    t = np.arange(int(dur * sr)) / sr
    f = _midi_hz(note)
    amp = np.minimum(t / 0.005, 1.0) * np.exp(-t / (dur * 0.6))
    return (
        np.sin(2 * np.pi * f * t)
        + 0.35 * np.sin(4 * np.pi * f * t)
        + 0.15 * np.sin(6 * np.pi * f * t)
    ) * amp


def _chord(sr: int, root: int, dur: float, bright: bool) -> np.ndarray:
    t = np.arange(int(dur * sr)) / sr
    notes = (root, root + 3, root + 7, root + 10)
    attack = 0.004 if bright else 0.08
    amp = np.minimum(t / attack, 1.0) * (
        np.exp(-t / (dur * 0.5)) if bright else np.minimum(1.0, (dur - t) / 0.1).clip(0)
    )
    sig = np.zeros_like(t)
    for k, nt in enumerate(notes):
        f = _midi_hz(nt)
        sig += np.sin(2 * np.pi * f * t + k) + (0.3 * np.sin(4 * np.pi * f * t) if bright else 0)
    return sig * amp / len(notes)


class DemoSource(AudioSource):
    """An endless demo track as an audio source (real time by default)."""

    def __init__(
        self,
        genre: str = "house",
        seed: int = 0,
        sample_rate: int = 48000,
        realtime: bool = True,
        bpm: float | None = None,
        seconds: float | None = None,
    ) -> None:
        super().__init__(sample_rate, name=f"demo:{genre}")
        self.track = DemoTrack(genre, seed, bpm=bpm, sample_rate=sample_rate)
        self.realtime = realtime
        self.limit = None if seconds is None else int(seconds * sample_rate)
        self._pending = np.zeros(0, dtype=np.float32)
        self._pacer = Pacer(sample_rate)

    def _next(self, out: np.ndarray, timeout: float | None) -> bool:
        n = out.shape[0]
        if self.limit is not None and self.position >= self.limit:
            return False
        while self._pending.shape[0] < n:
            self._pending = np.concatenate([self._pending, self.track.next_samples()])
        out[:] = self._pending[:n]
        self._pending = self._pending[n:]
        if self.realtime:
            self._pacer.wait_until(self.position + n)
        return True
