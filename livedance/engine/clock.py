"""The clock side: which motion time the display shows for each audio frame.

`BeatSync` is the motion clock: it plays the model's motion faster or slower so its
kinematic beats land on the music's beats (and the groove accents them), one advance per
audio hop. `DisplayClock` is what the tick shows of it: the same clock made smooth across
the tick's own 60 Hz. The look-ahead (latency compensation, the step's lead) is asked of
`BeatSync.ahead`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from livedance.config import EngineConfig
from livedance.motion.kinematics import forward_kinematics
from livedance.motion.vector import from_motion_vector

if TYPE_CHECKING:
    from livedance.engine.forecast import MotionState


class DisplayClock:
    """The motion time the tick shows: the audio clock's made smooth. Hops and ticks are
    two 60 Hz clocks: a tick finds no new hop, the next finds two, so the audio clock
    moves 0 then 2 frames a tick (more at the beat-sync clock's 1.35x rate) and every such
    stutter showed as a jolt. The display clock moves by the clock's current rate each
    tick and takes back PULL of its error; it never runs backward, and jumps to the audio
    clock past SNAP frames (a seek, a stall). Offline, one hop a tick, it is the audio
    clock exactly."""

    # How much of the error against the audio clock each tick takes back, and the error
    # (motion frames) past which it jumps to the audio clock.
    PULL = 0.15
    SNAP = 6.0

    def __init__(self) -> None:
        self.t: float | None = None

    def show(self, target: float, step: float, exact: bool = False) -> float:
        """The time to show for audio-clock time `target`, the clock moving `step` motion
        frames a frame now; `exact`: the audio clock itself (offline)."""
        d = self.t
        if exact or d is None or abs(target - d) > self.SNAP:
            d = target
        else:
            d = max(d, d + step + self.PULL * (target - d - step))
        self.t = d
        return d


LEVELS = (0.5, 1.0, 2.0)  # kinematic beats per music beat that beat sync may lock to


class BeatSync:
    """Beat sync: the model's motion is played at `lo`..`hi` times its speed so that its
    kinematic beats (minima of joint speed) land on the music's beats. Each audio frame
    advances the motion clock by `rate`; the rate eases toward the one that brings the
    next kinematic beat in the forecast onto the beat grid of the tracker (or MIDI clock).
    No tempo, or no kinematic beat in sight: 1x.

    Metrical level: the dance may step on every beat, every other beat, or twice a beat
    (LEVELS). The level that needs the least warp of the dance's own kinematic beat period
    is chosen, with hysteresis: a better level must stay better by `switch_margin` (in
    log rate) for `switch_beats` music beats. So 80-180 BPM are all danced in time, and a
    tempo change moves the level or the rate within a bar or two.

    Groove: on top of that rate, the motion clock slows into each beat and hurries between
    (rate x (1 - depth cos(2 pi phase)), which averages to 1 over a beat; depth is groove,
    up to 1.5 times it for an accent slower than 30 frames), so the shown
    motion's speed dips on the beat, as a dancer hits the beat: a kinematic beat lands on
    it whatever the model's own timing. Above HALF_TIME_BPM the accent falls on every
    other beat (half-time, the way drum & bass is danced). The groove also evens out the
    model's own speed contour (`_evening`: its dips played faster, its peaks slower, by
    min(1, 1.5 groove)), so its own dips, every 30-40 frames whatever the tempo, do not
    add kinematic beats between the accents. groove 0 leaves the model's timing to the
    loop above alone.

    `advance` runs on the audio thread, `update_beats` after each model step; they share
    only `kbeats` and `k_period`, replaced whole (no locks)."""

    HALF_TIME_BPM = (135.0, 145.0)  # accent every other beat above 145, every beat below 135
    ACCENT_SLEW = 0.12  # the accent factor's largest change a frame (a phase jump eases in)
    FLATTEN_PER_GROOVE = 1.5  # the model's own speed contour is evened by min(1, 1.5 groove)
    FLATTEN_RANGE = (0.67, 1.5)  # the evening factor's bounds (a held pose is not sped up)

    def __init__(
        self,
        fps: float = 60.0,
        lo: float = 0.75,
        hi: float = 1.35,
        enabled: bool = True,
        ease: float = 0.25,
        groove: float = EngineConfig.groove,
    ) -> None:
        self.fps, self.lo, self.hi, self.enabled, self.ease = fps, lo, hi, enabled, ease
        self.groove = groove
        self.m = -1.0  # motion time of the current audio frame
        self.step = 1.0  # motion frames the last audio frame advanced the clock by
        self.rate = 1.0  # the loop's rate (the dance's tempo against the music's)
        self.accent = 1.0  # the groove's factor on it this frame
        self.half_time = False
        self._acc_phase = 0.0  # accent phase (0..1) of the current frame
        self._acc_step = 0.0  # accent phase per frame
        self._depth = groove  # the accent's depth now (deeper for a slow accent)
        self.kbeats: np.ndarray = np.empty(0)
        # (first motion frame, the model's speed per frame from it, their mean): the
        # contour the groove evens out; replaced whole after each step
        self.contour: tuple[int, np.ndarray, float] = (0, np.ones(1), 1.0)
        self.flat = 1.0  # the evening factor this frame
        self.k_period = 0.0  # the dance's own kinematic beat period (motion frames), 0: unknown
        self.level = 1.0
        self.level_changes = 0
        self.switch_margin, self.switch_beats = 0.12, 4.0
        self.kp, self.ki = 2.0, 0.2  # tuned on demo tracks (seeds 2001-2006) not in the report
        self._i = 0.0
        self._p = 0.0
        self._better = 0.0  # frames the best other level has been clearly better
        self._candidate = 1.0

    def update_beats(self, state: MotionState) -> None:
        first, frames = state.frames_around_now(back=60)
        if len(frames) < 4:
            return
        trans, rots = from_motion_vector(frames, project=False)
        pos, _ = forward_kinematics(rots, trans)
        speed = np.linalg.norm(np.diff(pos, axis=0), axis=-1).mean(axis=-1)
        sm = np.convolve(speed, [0.25, 0.5, 0.25], mode="same")
        i = np.arange(1, len(sm) - 1)
        minima = i[(sm[i] < sm[i - 1]) & (sm[i] <= sm[i + 1])]
        # Only clear dips count (a wiggle is not a beat): well below the local peak.
        peak = np.array([sm[max(k - 6, 0) : k + 7].max() for k in minima])
        minima = minima[sm[minima] < 0.8 * peak] if len(minima) else minima
        # speed[k] is the motion between frames k and k+1: its time is k + 0.5
        kb = first + minima + 0.5
        self.contour = (first, sm, float(sm.mean()))
        if len(kb) >= 3:  # the dance's own beat period, smoothed over steps
            iv = float(np.median(np.diff(kb)))
            if 6.0 <= iv <= 120.0:
                self.k_period = iv if self.k_period == 0 else 0.8 * self.k_period + 0.2 * iv
        self.kbeats = kb[kb > first + 48]  # the recent past and the forecast

    def _need(self, level: float, bpm: float) -> float:
        """|log| of the rate that level needs (its warp of the dance), plus 1 where that
        rate is outside lo..hi (the level could not lock)."""
        grid = 60.0 * self.fps / bpm / level  # audio frames per kinematic beat wanted
        rate = self.k_period / grid
        return abs(float(np.log(rate))) + (0.0 if self.lo <= rate <= self.hi else 1.0)

    def _choose_level(self, bpm: float) -> None:
        if self.k_period <= 0:
            return
        need = {lv: self._need(lv, bpm) for lv in LEVELS}
        best = min(need, key=lambda lv: need[lv])
        if best == self.level or need[best] > need[self.level] - self.switch_margin:
            self._better = 0.0
            return
        if best != self._candidate:
            self._candidate, self._better = best, 0.0
        self._better += 1.0
        if self._better >= self.switch_beats * 60.0 * self.fps / bpm:
            self.level, self._better = best, 0.0
            self.level_changes += 1
            # Start the integral at the rate the new level needs: no slow re-learning.
            grid = 60.0 * self.fps / bpm / best
            self._i = float(np.clip(self.k_period / grid - 1.0, self.lo - 1, self.hi - 1))

    def grid_phase(self, phase: float, beat: int) -> float:
        """Phase (0..1) on the grid of the current level: twice a beat, every beat, or
        every other beat (by the beat count's parity)."""
        if self.level >= 2.0:
            return (2.0 * phase) % 1.0
        if self.level <= 0.5:
            return ((max(beat, 0) % 2) + phase) / 2.0
        return phase

    def advance(self, phase: float, bpm: float, beat: int = 0) -> float:
        """One audio frame: advance the motion clock. A phase-locked loop: each kinematic
        beat that plays is compared with the beat grid (late: its phase after a grid
        line; early: before one); the rate gets a proportional kick and an integral that
        learns the tempo ratio between the dance and the music."""
        on = self.enabled and bpm > 0
        if not on:
            self._i *= 0.99  # no tempo: relax back to 1x
            target = 1.0 + self._i
        else:
            self._choose_level(bpm)
            m0, m1 = self.m, self.m + self.rate * self.accent * self.flat
            crossed = self.kbeats[(self.kbeats > m0) & (self.kbeats <= m1)]
            if crossed.size:
                ph = self.grid_phase(phase, beat)
                err = ph if ph < 0.5 else ph - 1.0  # grid periods late (+) or early (-)
                self._i = float(np.clip(self._i + self.ki * err, self.lo - 1, self.hi - 1))
                self._p = self.kp * err
            self._p *= 0.97
            target = 1.0 + self._i + self._p
        target = float(np.clip(target, self.lo, self.hi))
        self.rate += (target - self.rate) * self.ease
        if on and self.groove > 0:
            want = self._groove(phase, bpm, beat)
            self.flat = self._evening()
        else:
            want, self._acc_step, self.flat = 1.0, 0.0, 1.0
        self.accent += float(np.clip(want - self.accent, -self.ACCENT_SLEW, self.ACCENT_SLEW))
        self.step = self.rate * self.accent * self.flat
        self.m += self.step
        return self.m

    def _evening(self) -> float:
        """The factor that evens out the model's own speed contour at the motion time now:
        played faster where its motion dips, slower where it peaks, (mean / speed)^a, so
        the groove's dip on the beat is the one the audience sees (the model's own dips,
        every 30-40 frames whatever the tempo, would add kinematic beats between). Its
        mean over the motion is about 1: the dance keeps its tempo."""
        a = min(1.0, self.FLATTEN_PER_GROOVE * self.groove)
        first, sm, mean = self.contour
        i = math.floor(self.m) - first  # speed[k] is the motion from frame k to k + 1
        if a <= 0 or not 0 <= i < len(sm) or mean <= 1e-6:
            return 1.0
        lo, hi = self.FLATTEN_RANGE
        # builtins, not numpy: this runs on the audio thread every frame
        return min(max((mean / max(float(sm[i]), 1e-6)) ** a, lo), hi)

    def _groove(self, phase: float, bpm: float, beat: int) -> float:
        """The accent factor wanted this frame: lowest on the accented beat."""
        lo, hi = self.HALF_TIME_BPM
        self.half_time = bpm > hi or (self.half_time and bpm >= lo)
        per = 2.0 if self.half_time else 1.0  # beats per accent
        self._acc_phase = ((max(beat, 0) % 2) + phase) / 2.0 if self.half_time else phase
        self._acc_step = bpm / (60.0 * self.fps * per)
        # A slow accent (long period) must dip deeper to stay the clearest dip in the
        # shown speed: the model's own dips come every 30-40 frames and would otherwise
        # add kinematic beats between the accents (measured: 84 BPM danced at 1.19x).
        period = 1.0 / max(self._acc_step, 1e-9)
        self._depth = min(0.8, self.groove * float(np.clip(period / 30.0, 1.0, 1.5)))
        return 1.0 - self._depth * float(np.cos(2.0 * np.pi * self._acc_phase))

    def ahead(self, frames: int) -> float:
        """The motion time `frames` audio frames from now at the rates to come (latency
        compensation: the pose for the sound the audience hears then): the loop's rate
        held, the groove's accent followed along its phase."""
        if frames <= 0 or self._acc_step == 0.0:
            return self.m + frames * self.rate * self.accent * self.flat
        d = 2.0 * np.pi * self._acc_step
        th = 2.0 * np.pi * self._acc_phase
        # sum over i = 1..n of cos(th + i d), in closed form
        s = (
            np.sin(frames * d / 2) / np.sin(d / 2) * np.cos(th + (frames + 1) * d / 2)
            if abs(d) > 1e-9
            else frames * np.cos(th)
        )
        return self.m + self.rate * self.flat * float(frames - self._depth * s)
