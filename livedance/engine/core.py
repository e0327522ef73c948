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
                     want_euler: bool = False) -> Pose:
    # Forecast vectors are already projected onto rotations: no SVD on the tick.
    trans, rots = from_motion_vector(vec[None], project=False)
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
