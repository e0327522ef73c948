"""Causal bar tracking: which beat of the bar this is (1-4 in 4/4, 1-3 in 3/4).

Fed every frame (raw chroma, kick- and snare-band onsets) and told when the beat tracker
fires a beat. Each finished beat interval gives downbeat evidence for the beat that
opened it, from two cues, each in units of its own recent mean:

- harmonic change: the cosine distance between the mean chroma of the interval before
  and after the beat (chords change on bar lines);
- kick over snare: the kick band's accent right after the beat minus the snare band's
  (the kick marks beat 1, the backbeat snare 2 and 4; in an intro with no kick both
  bands hear the snare and the cue stays silent instead of pointing at the backbeat).

The evidence is known one beat late, which is fine: it is accumulated, per metre (3 and
4 beats), into leaky scores over the beat counter's offset within the bar, and the bar
phase is the offset whose cues stand out most. A rival offset (or metre) must lead by a
margin on several beats in a row before it wins, so one odd fill does not move the bar
line; a tempo re-lock starts afresh.
"""

from __future__ import annotations

import numpy as np

METERS = (3, 4)
DECAY = 0.9  # per beat: a memory of ~2-3 bars per offset
CUE_WEIGHTS = np.array([1.0, 1.0])  # harmonic change, kick over snare
SWITCH_MARGIN = 0.15  # a rival must lead by this fraction of the cues' typical size...
SWITCH_BEATS = 4  # ...on this many beats in a row
METER_RATIO = 1.5  # 3/4 only where its contrast beats 4/4's by this much
MIN_BEATS = 8  # no bar phase before this many beats
EV_CAP = 3.0  # one beat's cue, in units of its recent mean, at most (a fill, a crash)
EARLY = 0.2  # the part of a beat interval where the beat's own accent is looked for


class BarTracker:
    def __init__(self, fps: float = 60.0) -> None:
        self.fps = fps
        self._chroma = np.zeros(12)  # sum over the current beat interval
        self._prev_chroma = np.zeros(12)  # mean over the previous interval
        self._accent = np.zeros(2)  # kick, snare: peak at the start of the interval
        self._cue_mean = np.zeros(3)  # change, kick, snare: running means at beats
        self._frames = 0  # frames in the current interval
        self._early = 4  # frames of the interval still counted as "at the beat"
        self._next_early = 4
        self._have_prev = False  # an interval has ended before the current one
        self._scores = {m: np.zeros((2, m)) for m in METERS}  # cue x offset
        self._beats = 0  # beats since the last reset
        self.meter = 4
        self._offset = 0  # beat counter value (mod meter) of a downbeat
        self._rival: tuple[int, int] | None = None
        self._rival_count = 0
        self.beat_in_bar = 0  # 1..meter at the last beat; 0 while unknown
        self.confidence = 0.0

    def reset(self) -> None:
        """Forget the bar phase (a new track or tempo)."""
        for s in self._scores.values():
            s[:] = 0.0
        self._beats = 0
        self._have_prev = False
        self._rival, self._rival_count = None, 0
        self.beat_in_bar = 0
        self.confidence = 0.0

    def frame(self, chroma: np.ndarray, kick: float, snare: float, beat_period: float) -> None:
        """One feature frame: raw chroma and the kick and snare bands' onset strengths."""
        self._chroma += chroma
        self._frames += 1
        if self._frames <= self._early:
            acc = self._accent
            acc[0] = max(acc[0], kick)
            acc[1] = max(acc[1], snare)
        self._next_early = max(2, int(EARLY * beat_period))

    def beat(self, index: int) -> int:
        """A beat fired (the beat tracker's running count `index`); returns its position
        in the bar (1..meter) or 0 while the bar phase is unknown."""
        if self._frames:
            mean = self._chroma / self._frames
            a, b = np.linalg.norm(mean), np.linalg.norm(self._prev_chroma)
            change = 1.0 - float(mean @ self._prev_chroma) / (a * b) if a * b > 1e-12 else 0.0
            if self._have_prev:
                # The interval that just ended opened with the previous beat: its cues are
                # the change into it and the accents at its start.
                raw = np.array([change, self._accent[0], self._accent[1]])
                self._cue_mean += (raw - self._cue_mean) * (0.25 if self._beats < 8 else 0.05)
                x = np.minimum(raw / np.maximum(self._cue_mean, 1e-9), EV_CAP)
                self._add(index - 1, np.array([x[0], x[1] - x[2]]))
            self._have_prev = True
            self._prev_chroma = mean
        self._chroma[:] = 0.0
        self._frames = 0
        self._accent[:] = 0.0
        self._early = self._next_early
        self._beats += 1
        if self._beats < MIN_BEATS:
            self.beat_in_bar = 0
            return 0
        self.beat_in_bar = (index - self._offset) % self.meter + 1
        return self.beat_in_bar

    def _add(self, index: int, ev: np.ndarray) -> None:
        for m, s in self._scores.items():
            s *= DECAY
            s[:, index % m] += ev
        prof, scale = self._profiles()
        contrast = {m: float(p.max() - np.median(p)) / scale for m, p in prof.items()}
        best_m = 3 if contrast[3] > METER_RATIO * contrast[4] else 4
        best_r = int(np.argmax(prof[best_m]))
        self.confidence = float(np.clip(contrast[best_m], 0.0, 1.0))
        if (best_m, best_r) == (self.meter, self._offset):
            self._rival, self._rival_count = None, 0
            return
        lead = (prof[best_m][best_r] - prof[self.meter][self._offset % self.meter]) / scale
        if self._beats >= 2 * MIN_BEATS and lead < SWITCH_MARGIN:
            self._rival, self._rival_count = None, 0
            return
        if self._rival == (best_m, best_r):
            self._rival_count += 1
        else:
            self._rival, self._rival_count = (best_m, best_r), 1
        if self._beats < 2 * MIN_BEATS or self._rival_count >= SWITCH_BEATS:
            self.meter, self._offset = best_m, best_r
            self._rival, self._rival_count = None, 0

    def _profiles(self) -> tuple[dict[int, np.ndarray], float]:
        """Per metre, the weighted cues' standing at each offset (score minus the mean
        over offsets: a cue with no bar structure, a kick on every beat, adds nothing),
        and the cues' typical size, to judge a lead by."""
        prof = {
            m: CUE_WEIGHTS @ (s - s.mean(axis=1, keepdims=True)) for m, s in self._scores.items()
        }
        s4 = self._scores[4]
        scale = float(CUE_WEIGHTS @ np.abs(s4).mean(axis=1)) + 1e-9
        return prof, scale
