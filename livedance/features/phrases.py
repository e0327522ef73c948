"""Causal phrase tracking: bars grouped into phrases (8 bars, or what `phrase_bars`
says), and section changes (an intro ending, a breakdown, a drop, a new track after a
cut) found from the music's novelty, each with a confidence.

Fed every frame (loudness, the kick- and snare-band onsets, raw chroma, MFCCs) and told
each beat with its place in the bar. What a beat interval held is summarised when it
ends (log loudness, kick, snare, the chroma's shape, timbre). A section changes on a bar
line, so the head of each bar (its first JUDGE_BEATS beats, known that many beats after
the downbeat) is compared with the heads of the bars before it in the same section, in
units of how much one bar's head usually differs from the next one's. A head far from
them (NOVELTY_Z) starts a section: a phrase starts at that bar, with a confidence from
how far past the threshold the novelty was. Otherwise a phrase starts every
`phrase_bars` bars, counted from the last section change. A new tempo (a relock) starts
the count afresh, like the bar phase.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

NOVELTY_Z = 4.0  # a bar head this far (typical bar-to-bar units) from the section's: new
HISTORY_BARS = 4  # the bars a first beat is compared with (since the last section change)
JUDGE_BEATS = 2  # a bar's head: the beats after its downbeat a section is judged on
MIN_SECTION_BARS = 2  # a section lasts at least this long
SCALE_RATE = 0.1  # per bar: how fast the typical bar-to-bar difference is learnt
_N_MFCC = 12  # timbre: MFCCs 1-12 (a drum kit against pads: what a breakdown changes)
_D = 3 + 12 + _N_MFCC  # log loudness, kick, snare, chroma shape, timbre
_CHROMA = slice(3, 15)
_TIMBRE = slice(15, _D)


@dataclass
class Phrase:
    """A phrase start, reported JUDGE_BEATS beats after its downbeat."""

    bar: int  # the bar it starts on (bars since the tracker started, from 1)
    length: int  # bars in the phrase as counted (phrase_bars)
    section: bool  # a section change (novelty), not only the count
    confidence: float  # 0..1
    novelty: float  # the first beat's novelty (typical units)


class PhraseTracker:
    def __init__(self, phrase_bars: int = 8) -> None:
        if phrase_bars < 1:
            raise ValueError(f"phrase_bars {phrase_bars}: expected 1 or more")
        self.phrase_bars = phrase_bars
        self._acc = np.zeros(_D)
        self._frames = 0
        self._firsts: deque[np.ndarray] = deque(maxlen=HISTORY_BARS)
        self._scale = np.zeros(_D)  # typical |difference| between consecutive beats
        self._prev_first: np.ndarray | None = None  # the last bar's first beat
        self._bars_scaled = 0
        self._beats = 0
        self._pending: np.ndarray | None = None  # the first beat of a bar, being summed
        self._in_first = False
        self._head: list[np.ndarray] = []  # the summaries of the bar's first beats so far
        self.bar = 0  # bars counted (downbeats seen)
        self.bar_in_phrase = 0  # 1..phrase_bars; 0 before the first phrase
        self._since_section = 0
        self.last: Phrase | None = None  # the latest phrase start
        self.novelty = 0.0

    def reset(self) -> None:
        """Forget the phrase count (a tempo relock): the next downbeat starts one."""
        self._firsts.clear()
        self._prev_first = None
        self.bar_in_phrase = 0
        self._since_section = 0
        self._in_first = False

    def frame(
        self, rms: float, kick: float, snare: float, chroma: np.ndarray, mfcc: np.ndarray
    ) -> None:
        a = self._acc
        a[0] += np.log10(rms + 1e-5)
        a[1] += kick
        a[2] += snare
        a[_CHROMA] += chroma
        a[_TIMBRE] += mfcc[1 : 1 + _N_MFCC]
        self._frames += 1

    def _summary(self) -> np.ndarray:
        s = self._acc / max(self._frames, 1)
        c = s[_CHROMA]
        n = float(np.linalg.norm(c))
        s[_CHROMA] = c / n if n > 1e-9 else 0.0
        self._acc = np.zeros(_D)
        self._frames = 0
        return s

    def beat(self, beat_in_bar: int) -> Phrase | None:
        """A beat fired at position `beat_in_bar` (1..meter; 0 while the bar is unknown).
        Returns the phrase that started on this bar (known now, JUDGE_BEATS beats after
        its downbeat), or None."""
        just = self._summary() if self._frames else None  # the beat interval that ended
        if just is not None:
            self._beats += 1
        out = None
        if self._in_first and just is not None:
            self._head.append(just)
        if self._in_first and len(self._head) == JUDGE_BEATS:  # the bar's head has ended
            just = np.mean(self._head, axis=0)
            self._head.clear()
            self._in_first = False
            out = self._judge(just)
            if self._prev_first is not None and not (out is not None and out.section):
                # the typical difference between one bar's first beat and the next's
                d = np.abs(just - self._prev_first)
                rate = 0.3 if self._bars_scaled < 4 else SCALE_RATE
                self._scale += (d - self._scale) * rate
                self._bars_scaled += 1
            self._prev_first = just
            self._firsts.append(just)
        if beat_in_bar == 1:
            self.bar += 1
            self._in_first = True
            self._head.clear()
        return out

    def _judge(self, first: np.ndarray) -> Phrase | None:
        z = 0.0
        if len(self._firsts) >= 2 and self._bars_scaled >= 3:
            ref = np.mean(self._firsts, axis=0)
            scale = np.maximum(self._scale, 1e-3)
            # loudness and the two drum bands carry a section; harmony and timbre a share
            dev = np.abs(first - ref) / scale
            z = float(
                np.mean(np.sort(dev[:3])[-2:]) * 0.5
                + np.mean(dev[_CHROMA]) * 0.2
                + np.mean(dev[_TIMBRE]) * 0.3
            )
        self.novelty = z
        self._since_section += 1
        section = z > NOVELTY_Z and self._since_section > MIN_SECTION_BARS
        if section:
            self._since_section = 1
            self.bar_in_phrase = 1
            self._firsts.clear()  # the new section is what the next bars are compared with
            conf = float(np.clip((z - NOVELTY_Z) / NOVELTY_Z + 0.5, 0.5, 1.0))
        elif self.bar_in_phrase == 0 or self.bar_in_phrase >= self.phrase_bars:
            self.bar_in_phrase = 1
            conf = 0.4 if self._since_section > 1 else 0.3
        else:
            self.bar_in_phrase += 1
            return None
        self.last = Phrase(self.bar, self.phrase_bars, section, conf, z)
        return self.last
