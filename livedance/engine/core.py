"""The engine's motion state: committed history, the model's forecast, crossfades, and the
pose for any frame of the audio clock.

Frame f of the engine is audio hop f. A model step runs when the committed motion has
reached the current audio frame c: with the music window ending at c (the causal
alignment the model was trained with) it predicts frames c+1..c+N; the first K (the
stride) are committed, the rest stay tentative. The next step's prediction is crossfaded
into the tentative frames it overlaps, so stride > 1 shows no pops. A prediction with
NaN/inf or exploding values is dropped and the dancer is re-seeded.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from livedance.motion.kinematics import forward_kinematics
from livedance.motion.rotations import (
    matrix_to_euler,
    matrix_to_quaternion,
    quaternion_to_matrix,
    slerp,
)
from livedance.motion.vector import from_motion_vector, to_motion_vector

log = logging.getLogger(__name__)
EXPLODE = 1e3  # |value| beyond this in a motion vector is a broken prediction


@dataclass
class Pose:
    frame: int
    positions: np.ndarray  # (24, 3) world, metres
    quats: np.ndarray  # (24, 4) local, x y z w
    trans: np.ndarray  # (3,)
    euler: np.ndarray | None  # (24, 3) local, degrees, extrinsic xyz (TouchDesigner)
    held: bool  # no forecast for this frame: the last available pose was held


class MotionState:
    def __init__(self, runtime, seed: np.ndarray, stride: int = 4) -> None:
        self.runtime = runtime
        cfg = runtime.config
        self.cfg = cfg
        self.m = cfg.motion_frames
        self.n = cfg.n_pred
        self.stride = stride
        self.seed = np.asarray(seed[-self.m:], dtype=np.float32)
        self.history = self.seed.copy()  # committed frames c-M+1 .. c
        self.c = -1  # frame index of the last committed frame
        self.tentative = np.zeros((0, cfg.motion_dim), np.float32)  # frames c+1 ..
        self.steps = 0
        self.reseeds = 0
        self.last_vec = self.history[-1].copy()

    @property
    def stride(self) -> int:
        return self._stride

    @stride.setter
    def stride(self, k: int) -> None:
        self._stride = int(min(max(k, 1), self.runtime.config.n_pred))

    def reseed(self, seed: np.ndarray | None = None) -> None:
        """Restart from a seed motion, placed where the dancer stands now."""
        s = np.array(seed[-self.m:] if seed is not None else self.seed, dtype=np.float32)
        here = self.history[-1, [0, 2]]
        if np.isfinite(here).all():
            s[:, [0, 2]] += here - s[-1, [0, 2]]
        self.history = s
        self.tentative = self.tentative[:0]
        self.reseeds += 1

    def needs_step(self, audio_frame: int) -> bool:
        return audio_frame >= self.c

    def step(self, music: np.ndarray, audio_frame: int) -> None:
        """One model step with the music window ending at `audio_frame` (>= c)."""
        if audio_frame > self.c:  # the model fell behind: jump the history to now
            self._advance_to(audio_frame)
        pred = self.runtime.predict(self.history, music)
        if not np.isfinite(pred).all() or np.abs(pred).max() > EXPLODE:
            log.warning("model output was not finite or exploded; re-seeding")
            self.reseed()
            self.c = audio_frame  # the seed stands for "now"; the next hop tries again
            return
        trans, rots = from_motion_vector(pred)
        pred = to_motion_vector(trans, rots).astype(np.float32)
        overlap = min(len(self.tentative), self.n)
        if overlap:  # crossfade: frames already forecast move gradually to the new ones
            w = (np.arange(1, overlap + 1) / (overlap + 1))[:, None].astype(np.float32)
            blend = (1 - w) * self.tentative[:overlap] + w * pred[:overlap]
            t2, r2 = from_motion_vector(blend)
            pred[:overlap] = to_motion_vector(t2, r2)
        k = self.stride
        self.history = np.concatenate([self.history[k:], pred[:k]])
        self.tentative = pred[k:]
        self.c += k
        self.steps += 1

    def _advance_to(self, frame: int) -> None:
        """Commit tentative frames (or hold the last one) up to `frame`."""
        need = frame - self.c
        take = self.tentative[:need]
        if len(take) < need:
            last = take[-1:] if len(take) else self.history[-1:]
            take = np.concatenate([take, np.repeat(last, need - len(take), axis=0)])
        self.history = np.concatenate([self.history, take])[-self.m:]
        self.tentative = self.tentative[need:]
        self.c = frame

    def vector_at_time(self, t: float) -> tuple[np.ndarray, bool, bool]:
        """The motion vector at fractional motion time `t` (linear between frames), whether
        it was held, and whether it is a blend (its rotations then need projecting)."""
        i0 = int(np.floor(t))
        w = t - i0
        v0, held = self.vector_at(i0)
        if w < 1e-3:
            return v0, held, False
        v1, held1 = self.vector_at(i0 + 1)
        if held1:
            return v0, held, False
        return (1.0 - w) * v0 + w * v1, held, True

    def frames_around_now(self, back: int = 12) -> tuple[int, np.ndarray]:
        """(motion frame of the first row, the last `back` committed frames followed by the
        forecast): what beat sync looks at."""
        return self.c - back + 1, np.concatenate([self.history[-back:], self.tentative])

    def vector_at(self, frame: int) -> tuple[np.ndarray, bool]:
        """The motion vector for `frame` and whether it had to be held."""
        if frame <= self.c:
            i = self.m - 1 - (self.c - frame)
            return self.history[max(i, 0)], False
        j = frame - self.c - 1
        if j < len(self.tentative):
            return self.tentative[j], False
        last = self.tentative[-1] if len(self.tentative) else self.history[-1]
        return last, True


def pose_from_vector(vec: np.ndarray, frame: int, held: bool, energy: float = 1.0,
                     want_euler: bool = False, project: bool = False) -> Pose:
    # Forecast vectors are already projected onto rotations: no SVD on the tick, unless
    # the vector is a blend of two frames (beat sync between frames).
    trans, rots = from_motion_vector(vec[None], project=project)
    if abs(energy - 1.0) > 1e-6:  # scale each joint's rotation away from rest (not root)
        q = matrix_to_quaternion(rots[0, 1:])
        ident = np.zeros_like(q)
        ident[:, 3] = 1.0
        rots = rots.copy()
        rots[0, 1:] = quaternion_to_matrix(slerp(ident, q, energy))
    pos, _ = forward_kinematics(rots, trans)
    quats = matrix_to_quaternion(rots[0])
    euler = matrix_to_euler(rots[0], "xyz") if want_euler else None
    return Pose(frame, pos[0].astype(np.float32), quats.astype(np.float32),
                trans[0].astype(np.float32), euler, held)


class BeatSync:
    """Beat sync: the model's motion is played at 0.8-1.25x (the speed range the training
    pairs were warped with) so that its kinematic beats (minima of joint speed) land on
    the music's beats. Each audio frame advances the motion clock by `rate`; the rate
    eases toward the one that brings the next kinematic beat in the forecast onto the next
    beat of the tracker (or MIDI clock). No tempo, or no kinematic beat in sight: 1x.

    `advance` runs on the audio thread, `update_beats` after each model step; they share
    only `kbeats`, replaced whole (no locks)."""

    def __init__(self, fps: float = 60.0, lo: float = 0.8, hi: float = 1.25,
                 enabled: bool = True, ease: float = 0.25) -> None:
        self.fps, self.lo, self.hi, self.enabled, self.ease = fps, lo, hi, enabled, ease
        self.m = -1.0  # motion time of the current audio frame
        self.rate = 1.0
        self.kbeats = np.empty(0)
        self.kp, self.ki = 2.0, 0.2  # tuned on demo tracks (seeds 2001-2006) not in the report
        self._i = 0.0
        self._p = 0.0

    def update_beats(self, state: MotionState) -> None:
        first, frames = state.frames_around_now()
        if len(frames) < 4:
            return
        trans, rots = from_motion_vector(frames, project=False)
        pos, _ = forward_kinematics(rots, trans)
        speed = np.linalg.norm(np.diff(pos, axis=0), axis=-1).mean(axis=-1)
        sm = np.convolve(speed, [0.25, 0.5, 0.25], mode="same")
        i = np.arange(1, len(sm) - 1)
        minima = i[(sm[i] < sm[i - 1]) & (sm[i] <= sm[i + 1])]
        # Only clear dips count (a wiggle is not a beat): well below the local peak.
        peak = np.array([sm[max(k - 6, 0):k + 7].max() for k in minima])
        minima = minima[sm[minima] < 0.8 * peak] if len(minima) else minima
        # speed[k] is the motion between frames k and k+1: its time is k + 0.5
        self.kbeats = first + minima + 0.5

    def advance(self, phase: float, bpm: float) -> float:
        """One audio frame: advance the motion clock. A phase-locked loop: each kinematic
        beat that plays is compared with the beat grid (late: its phase after a beat;
        early: before one); the rate gets a proportional kick and an integral that
        learns the tempo ratio between the dance and the music."""
        if not (self.enabled and bpm > 0):
            self._i *= 0.99  # no tempo: relax back to 1x
            target = 1.0 + self._i
        else:
            m0, m1 = self.m, self.m + self.rate
            crossed = self.kbeats[(self.kbeats > m0) & (self.kbeats <= m1)]
            if crossed.size:
                err = phase if phase < 0.5 else phase - 1.0  # beats late (+) or early (-)
                self._i = float(np.clip(self._i + self.ki * err, self.lo - 1, self.hi - 1))
                self._p = self.kp * err
            self._p *= 0.97
            target = 1.0 + self._i + self._p
        target = float(np.clip(target, self.lo, self.hi))
        self.rate += (target - self.rate) * self.ease
        self.m += self.rate
        return self.m
