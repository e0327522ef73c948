"""Causal beat and tempo tracking for dance music, one feature frame at a time.

Two parts, both fed by onset functions of the spectral front end:

- Tempo: every `TEMPO_EVERY` frames, the autocorrelation of the last 5 s of the full-band
  onset function (weighted toward its last 1.5 s) is scored at each candidate tempo in the
  dance range, counting the beat lag, its 2- and 4-beat multiples (4/4 metre: a 2/3-tempo
  or off-beat period scores low there) and its subdivision (binary, or ternary for a
  triplet/swing feel, at a discount: a 3+3+2 syncopation must not pass for triplets of a
  4/3 tempo) under a broad log-tempo prior centred on 120 BPM. The estimates feed a causal
  Viterbi over tempo: a tempo's path may drift a little per estimate (a ramp) or jump
  anywhere at a cost, and the reported tempo changes level only once its path has trailed
  the best one by a margin. A song whose evidence wavers between 88, 118 and 176 BPM from
  bar to bar so holds one level; a cut to a new track, whose old tempo's evidence is gone,
  re-locks in seconds. A re-lock resets the phase.
- Phase: a beat clock advances by 1/period each frame. The kick-band and snare-band onset
  functions are each accumulated into a histogram over the clock's phase; the beat-phase
  histogram combines them, each band weighed by how clearly it accents one phase (in one
  song the kick marks the beat while the snare plays the off-beat, in another the kick
  pumps every half beat and the backbeat decides). The histograms age only as fast as new
  onset energy arrives, so in a breakdown with no kick they keep their shape and the grid
  runs on. Beats are placed at the peak, moved earlier by the analysis window's delay, and
  fire when the clock crosses them; the next beat time is predicted from the clock (the
  engine anticipates it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TEMPO_EVERY = 10  # frames between tempo estimates
ACF_SECONDS = 5.0
RECENCY_S = 1.5  # time constant of the tempo window's weighting toward recent onsets
JUMP_COST = 4.0  # tempo path: evidence (in best-estimate units) a change of level needs
SWITCH_MARGIN = 2.0  # ... and by how much the current tempo's path must trail the best
DRIFT_BINS = 4  # tempo path: bins a tempo may drift per estimate (1 BPM)
DRIFT_COST = 0.05
SUB_WEIGHT = 0.5
SETTLE_S = 8.0  # after the first lock the best path's tempo is followed freely this long
SETTLE_JUMP = 0.25  # ... and the tempo path's jump cost is this fraction of JUMP_COST
TERNARY = 0.5  # a ternary subdivision counts this much of a binary one
BAND_WEIGHTS = np.array([0.2, 1.0])  # kick, snare: priors on the phase evidence
PHASE_BINS = 64
PRIOR_CENTRE_BPM = 120.0
PRIOR_OCTAVES = 0.9  # width (std) of the log2-tempo prior
ACF_UPSAMPLE = 4
PLL_PHASE_GAIN = 0.08  # per frame, on the beat position
PLL_RATE_GAIN = 0.002  # per frame, on the clock rate (removes a steady tempo error)
PLL_RATE_LIMIT = 0.04
PEAK_SWITCH_RATIO = 1.25  # a rival histogram peak must be this much higher to win
HIST_BEATS = 10.0
LOW_WEIGHT = 0.3  # kick band (and bass) in the beat-phase onset function
MID_WEIGHT = 1.0  # snare/clap band: the backbeat lands on beats in nearly every genre


@dataclass
class BeatState:
    beat: bool = False  # a beat falls in this frame
    beat_time: float = 0.0  # audio-clock seconds of the last beat
    beat_index: int = -1  # beats so far, counting from 0
    bpm: float = 0.0  # 0 until a tempo is found
    phase: float = 0.0  # 0 at a beat, rising to 1 at the next
    confidence: float = 0.0  # 0..1
    next_beat_time: float = 0.0  # predicted audio-clock seconds of the next beat
    beat_in_bar: int = 0  # 1..bar_beats at the last beat (1: a downbeat); 0 while unknown
    bar_beats: int = 4  # beats per bar (4, or 3 in 3/4)
    downbeat: bool = False  # a downbeat falls in this frame


class BeatTracker:
    def __init__(
        self,
        fps: float = 60.0,
        tempo_min: float = 70.0,
        tempo_max: float = 180.0,
        delay_s: float = 0.0,
    ) -> None:
        if tempo_min * 2 > tempo_max:
            raise ValueError("tempo_min must be at most half of tempo_max")
        self.fps = fps
        self.delay_frames = delay_s * fps
        self.n_hist = int(ACF_SECONDS * fps)
        self._env = np.zeros(self.n_hist)  # full-band onset, newest last
        self._recency = np.exp(-np.arange(self.n_hist)[::-1] / (RECENCY_S * fps))
        self._ww: tuple[int, np.ndarray] = (0, np.zeros(0))  # (n, the weights' ACF)
        self._benv = np.zeros(self.n_hist)  # beat-weighted onset (normalised)
        self._bands = np.zeros((2, self.n_hist))  # kick and snare bands (normalised)
        self._level_mid = 1e-6
        self._level_low = 1e-6
        self._level_full = 1e-6
        self._bv_mean = 0.0
        self._settle = 0
        self._frame = 0
        self.bpms = np.arange(tempo_min, tempo_max + 1e-9, 0.25)
        self._prior = np.exp(-0.5 * (np.log2(self.bpms / PRIOR_CENTRE_BPM) / PRIOR_OCTAVES) ** 2)
        self.bpm = 0.0
        self._path = np.zeros_like(self.bpms)  # causal Viterbi scores over tempo
        self._first_lock = 0  # frame of the first tempo lock
        self.relocks = 0  # tempo (re-)locks so far: the bar phase starts afresh at each
        self._salience = 0.0
        self._hist = np.zeros(PHASE_BINS)  # beat-phase evidence, the bands combined
        self._hband = np.zeros((2, PHASE_BINS))  # per band: kick, snare
        self._clock = 0.0  # beat clock (beats)
        self._theta = 0.0  # smoothed beat position within the clock's cycle
        self._rate = 0.0  # PLL correction of the clock rate (fraction of the tempo)
        self._last_beat_pos = -np.inf  # clock value of the last beat fired
        self._last_beat_time = 0.0
        self._beat_index = -1
        self.state = BeatState()

    @property
    def period(self) -> float:
        """Beat period in frames (0 until a tempo is found)."""
        return 60.0 * self.fps / self.bpm if self.bpm else 0.0

    # -- tempo --
    def _tempo_scores(self, seconds: float = ACF_SECONDS) -> np.ndarray:
        n = min(self._frame, self.n_hist, int(seconds * self.fps))
        x = self._env[-n:] - self._env[-n:].mean()
        nfft = 1 << int(np.ceil(np.log2(2 * n)))
        # Recent onsets weigh more (RECENCY_S): after a cut the new track's evidence
        # outweighs the old one's within about a second and a half, not half the window.
        w = self._recency[-n:]
        power = np.abs(np.fft.rfft(x * w, nfft)) ** 2
        # Zero-padding the power spectrum 4x gives the autocorrelation at quarter-frame
        # lags, band-limited: linear interpolation between whole frames would pull every
        # tempo towards periods of a whole number of frames.
        up = ACF_UPSAMPLE
        acf = np.fft.irfft(power, nfft * up)[: n * up] * up
        # Unbiased: divided by the weights' own autocorrelation, so no decay with lag
        # (the same for every estimate once the window is full: kept).
        if self._ww[0] != n:
            ww = np.fft.irfft(np.abs(np.fft.rfft(w, nfft)) ** 2, nfft * up)[: n * up] * up
            self._ww = (n, np.maximum(ww, 0.05 * ww[0]))
        acf = acf / self._ww[1]
        if acf[0] <= 1e-12:
            return np.zeros_like(self.bpms)
        acf = acf / acf[0]
        lags = 60.0 * self.fps / self.bpms * up
        score = np.zeros_like(self.bpms)
        used = np.zeros_like(self.bpms)
        grid = np.arange(n * up)
        # The beat lag, 2- and 4-beat multiples (4/4 metre: a 2/3-tempo or off-beat period
        # scores low there) and the beat's subdivision, binary or ternary (a syncopated
        # figure such as 3+3+2 sixteenths repeats at a lag whose halves land nowhere).
        for mult, weight in ((1, 1.0), (2, 0.5), (4, 0.5)):
            lag = lags * mult
            ok = lag < (n - 1) * up
            score[ok] += weight * np.interp(lag[ok], grid, acf)
            used[ok] += weight
        sub = np.maximum(np.interp(lags / 2, grid, acf), TERNARY * np.interp(lags / 3, grid, acf))
        score += SUB_WEIGHT * sub
        used += SUB_WEIGHT
        # Average over the multiples that fit the window, so short windows do not
        # favour fast tempi (whose multiples all fit).
        return np.maximum(score / np.maximum(used, 1e-9), 0.0) * self._prior

    def _update_tempo(self) -> None:
        recent = self._benv[-int(2 * self.fps) :]
        if recent.mean() < 0.02:  # near silence or a breakdown: keep the tempo we have
            return
        scores = self._tempo_scores()
        top = float(scores.max())
        if top <= 0:
            return
        self._salience = float(np.clip(top / (np.mean(scores) + 1e-9) / 4.0, 0.0, 1.0))
        settling = not self.bpm or self._frame - self._first_lock < SETTLE_S * self.fps
        # While the first guess settles there is no level worth protecting: the path
        # follows the evidence closely, and holds what it has found once settled.
        self._path_step(scores / top, JUMP_COST * (SETTLE_JUMP if settling else 1.0))
        k = int(np.argmax(self._path))
        est = self._refine(self._path, k)
        if not self.bpm:
            if self._frame >= 2 * self.fps:
                self._set_tempo(est)
                self._first_lock = self._frame
            return
        if abs(np.log(est / self.bpm)) < 0.04:
            self.bpm += 0.15 * (est - self.bpm)
            return
        # The best path ends at another tempo; the current one is dropped only once its
        # own path trails by SWITCH_MARGIN (two near-tied paths do not flip the level
        # back and forth): a cut, a new track, or another metrical level for good.
        near = np.abs(np.log(self.bpms / self.bpm)) < 0.04
        early = self._frame - self._first_lock < SETTLE_S * self.fps  # a first guess
        if early or self._path[near].max() < -SWITCH_MARGIN:
            self._set_tempo(est)

    def _path_step(self, obs: np.ndarray, jump: float = JUMP_COST) -> None:
        """One step of a causal Viterbi over tempo: each tempo's best path score is its
        own (or a neighbour's, drifting) or any tempo's minus JUMP_COST, plus this
        estimate's evidence. Another metrical level wins only once its evidence has
        outweighed the jump over a sustained stretch; a genuine change does so in a few
        estimates because the old tempo's evidence is gone."""
        p = self._path
        best = p.copy()
        for d in range(1, DRIFT_BINS + 1):  # tempo drift, a ramp: cheap moves
            pen = DRIFT_COST * d
            best[d:] = np.maximum(best[d:], p[:-d] - pen)
            best[:-d] = np.maximum(best[:-d], p[d:] - pen)
        np.maximum(best, p.max() - jump, out=best)
        best += obs
        best -= best.max()
        self._path = best

    def _refine(self, scores: np.ndarray, k: int) -> float:
        if 0 < k < len(scores) - 1:
            a, b, c = scores[k - 1], scores[k], scores[k + 1]
            denom = a - 2 * b + c
            off = 0.5 * (a - c) / denom if denom < 0 else 0.0
            return float(self.bpms[k] + np.clip(off, -1, 1) * (self.bpms[1] - self.bpms[0]))
        return float(self.bpms[k])

    def _set_tempo(self, bpm: float) -> None:
        self.bpm = float(bpm)
        self.relocks += 1
        self._rate = 0.0
        # Re-lock: rebuild the phase histogram from the recent onsets at the new period.
        n = min(self._frame, int(2.0 * self.fps))  # the new track only, if possible
        self._settle = int(3 * self.fps)  # follow the global peak while it settles
        ages = np.arange(n)[::-1]  # 0 = this frame
        pos = (self._clock - ages / self.period) % 1.0
        self._hband[:] = 0.0
        for b in range(2):
            self._splat(self._hband[b], pos, self._bands[b, -n:] if n else np.zeros(0))
        self._combine()
        self._theta = self._peak()

    # -- phase --
    @staticmethod
    def _splat(hist: np.ndarray, pos: np.ndarray, val: np.ndarray) -> None:
        p = np.asarray(pos) * PHASE_BINS
        i0 = np.floor(p).astype(int) % PHASE_BINS
        w = p - np.floor(p)
        np.add.at(hist, i0, (1 - w) * val)
        np.add.at(hist, (i0 + 1) % PHASE_BINS, w * val)

    def _combine(self) -> None:
        """The phase histogram from the band histograms, each weighed by how clearly it
        accents one phase: in one song the kick marks the beat and the snare lands on the
        off-beat, in another the kick pumps every half beat and the backbeat decides."""
        h = self._hband
        mean = h.mean(axis=1) + 1e-12
        peaky = h.max(axis=1) / mean - 1.0
        w = BAND_WEIGHTS * np.maximum(peaky, 0.05) / mean
        self._hist = w @ h

    def _peak(self, near: float | None = None) -> float:
        """Phase of the histogram's peak. With `near`, the peak closest to that phase is
        kept unless another one is clearly higher (hysteresis between rival peaks, e.g.
        kicks on the beat and bass on the off-beat)."""
        h = self._hist
        sm = 0.5 * h + 0.25 * (np.roll(h, 1) + np.roll(h, -1))
        k = int(np.argmax(sm))
        if near is not None:
            c = int(round(near * PHASE_BINS)) % PHASE_BINS
            span = PHASE_BINS // 10
            idx = np.arange(c - span, c + span + 1) % PHASE_BINS
            local = int(idx[np.argmax(sm[idx])])
            if sm[k] < PEAK_SWITCH_RATIO * sm[local]:
                k = local
        a, b, c = sm[k - 1], sm[k], sm[(k + 1) % PHASE_BINS]
        denom = a - 2 * b + c
        off = 0.5 * (a - c) / denom if denom < 0 else 0.0
        return ((k + off) / PHASE_BINS) % 1.0

    def step(self, onset: float, onset_low: float, onset_mid: float, time_s: float) -> BeatState:
        """Advance one frame; `time_s` is the audio-clock time at the end of this frame."""
        self._frame += 1
        decay = np.exp(-1.0 / (8.0 * self.fps))  # level trackers forget over ~8 s
        self._level_low = max(onset_low, self._level_low * decay, 1e-6)
        self._level_full = max(onset, self._level_full * decay, 1e-6)
        self._level_mid = max(onset_mid, self._level_mid * decay, 1e-6)
        beat_val = (
            LOW_WEIGHT * onset_low / self._level_low + MID_WEIGHT * onset_mid / self._level_mid
        )
        self._env[:-1] = self._env[1:]
        self._env[-1] = onset / max(self._level_full, 1e-6) + beat_val
        self._benv[:-1] = self._benv[1:]
        self._benv[-1] = beat_val
        self._bands[:, :-1] = self._bands[:, 1:]
        self._bands[0, -1] = onset_low / self._level_low
        self._bands[1, -1] = onset_mid / self._level_mid
        if self._frame % TEMPO_EVERY == 0:
            self._update_tempo()
        st = self.state
        st.beat = False
        if not self.bpm:
            st.bpm, st.confidence = 0.0, 0.0
            return st
        period = self.period / (1.0 + self._rate)
        self._clock += 1.0 / period
        # Age the histogram as fast as onset energy arrives, measured against its recent
        # mean: a memory of about HIST_BEATS typical beats, that holds through breakdowns.
        self._bv_mean += (beat_val - self._bv_mean) / (8.0 * self.fps)
        g = min(beat_val / max(self._bv_mean, 1e-6), 4.0)
        self._hband *= max(1.0 - g / (HIST_BEATS * period), 0.0)
        ph = self._clock % 1.0 * PHASE_BINS
        i0 = int(ph) % PHASE_BINS
        w = ph - int(ph)
        self._hband[:, i0] += (1 - w) * self._bands[:, -1]
        self._hband[:, (i0 + 1) % PHASE_BINS] += w * self._bands[:, -1]
        self._combine()
        if self._settle > 0:
            self._settle -= 1
        target = self._peak(near=None if self._settle else self._theta)
        err = (target - self._theta + 0.5) % 1.0 - 0.5
        self._theta = (self._theta + PLL_PHASE_GAIN * err) % 1.0
        # Phase detector of the rate loop: strong onsets near the beat position that land
        # after it (in clock phase) mean the clock runs fast, before it that it runs slow.
        d = (self._clock - self._theta + 0.5) % 1.0 - 0.5
        if not self._settle and abs(d) < 0.08 and g > 1.5:
            self._rate = float(
                np.clip(
                    self._rate - PLL_RATE_GAIN * min(g, 3.0) * d, -PLL_RATE_LIMIT, PLL_RATE_LIMIT
                )
            )
        # Beat grid position: beats sit at the histogram peak, minus the analysis delay.
        pos = self._clock - self._theta + self.delay_frames / period
        if np.floor(pos) > np.floor(self._last_beat_pos) and pos - self._last_beat_pos > 0.6:
            frac = pos - np.floor(pos)
            t = time_s - frac * period / self.fps
            self._last_beat_pos = pos
            # After a re-lock the new grid may put a beat at or before the last one fired:
            # beats go forward in time, at least 0.6 of a period apart.
            if self._beat_index < 0 or t - self._last_beat_time > 0.6 * period / self.fps:
                self._last_beat_time = t
                self._beat_index += 1
                st.beat = True
        frac = pos - np.floor(pos)
        h = self._hist
        peaky = (h.max() - h.mean()) / (h.max() + 1e-12)
        st.beat_time = self._last_beat_time
        st.beat_index = self._beat_index
        st.bpm = self.bpm * (1.0 + self._rate)
        st.phase = float(frac)
        st.confidence = float(np.clip(peaky * (0.5 + 0.5 * self._salience), 0.0, 1.0))
        st.next_beat_time = time_s + (1.0 - frac) * period / self.fps
        return st
