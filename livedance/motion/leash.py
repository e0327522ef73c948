"""The stage leash: keeps the dancer's root on the stage. Generated dance wanders (the
model's root translation drifts a little each step, and over minutes that adds up); a
performer has a stage. When the root leaves a circle of `radius` metres around where the
show started, an offset eases it back at `speed` m/s at the edge, faster the further
out it is (+2 m/s per metre beyond), gentle enough to read as the dancer's own travel.
Applied to what is shown (OSC, window, recording), never to the model's own history, so
it does not change what the model predicts.

Feet stay where they are planted: a foot near the floor and slow is planted, and while the
same foot stays planted, its slide in the model's motion (foot skating, the model's own or
a re-seed's crossfade) is cancelled by the offset. The leash itself only pulls while no
foot is planted (between steps, in a turn on the ball of a foot that is moving), unless
the dancer is far outside (`radius + HARD_MARGIN`): pulling a standing dancer across the
floor is a skate too."""

from __future__ import annotations

import numpy as np

FEET = ((7, 10), (8, 11))  # SMPL left ankle, left foot (toes); right ankle, right foot
CONTACT_HEIGHT = 0.06  # m: a foot this close to the floor...
CONTACT_SPEED = 1.0  # m/s: ...and slower than this (horizontally) is planted
HARD_MARGIN = 0.75  # m beyond the radius: the leash pulls even a planted dancer


class StageLeash:
    def __init__(self, radius: float = 1.0, speed: float = 0.25, fps: float = 60.0,
                 foot_lock: bool = True) -> None:
        self.radius, self.speed, self.fps = float(radius), float(speed), float(fps)
        self.foot_lock = foot_lock
        self.origin: np.ndarray | None = None
        self.offset = np.zeros(3, np.float32)
        self._feet_xz: np.ndarray | None = None  # (2, 2) last frame's toes, model frame
        self._planted = -1  # the foot planted in the last frame (0 left, 1 right, -1 none)

    def update(self, root: np.ndarray, joints: np.ndarray | None = None,
               dt: float | None = None) -> np.ndarray:
        """The offset (3,) to add to every joint of this frame, given its root position
        and (for the foot lock) its joint positions (24, 3) in the model's frame."""
        if self.radius <= 0:
            return self.offset
        if self.origin is None:
            self.origin = np.array([root[0], 0.0, root[2]], np.float32)
        dt = 1.0 / self.fps if dt is None else dt
        planted = self._lock_feet(joints, dt) if self.foot_lock and joints is not None else -1
        d = root[[0, 2]] + self.offset[[0, 2]] - self.origin[[0, 2]]
        r = float(np.hypot(d[0], d[1]))
        if r > self.radius and np.isfinite(r) and (
                planted < 0 or r > self.radius + HARD_MARGIN):
            # The further out, the faster back: gentle at the edge, firm beyond it.
            excess = r - self.radius
            step = min(excess, (self.speed + 2.0 * excess) * dt)
            self.offset[[0, 2]] -= (step / r) * d
        return self.offset

    def _lock_feet(self, joints: np.ndarray, dt: float) -> int:
        """Cancel the planted foot's slide; returns which foot is planted (-1: none)."""
        j = np.asarray(joints)
        height = np.array([min(j[a, 1], j[t, 1]) for a, t in FEET])
        xz = np.array([j[t][[0, 2]] for _, t in FEET])
        prev, self._feet_xz = self._feet_xz, xz
        if prev is None or not np.isfinite(xz).all():
            self._planted = -1
            return -1
        speed = np.linalg.norm(xz - prev, axis=1) / dt
        down = (height < CONTACT_HEIGHT) & (speed < CONTACT_SPEED)
        if not down.any():
            self._planted = -1
            return -1
        # The lower planted foot; the one already planted keeps it while both are down.
        foot = self._planted if self._planted >= 0 and down[self._planted] else \
            int(np.argmin(np.where(down, height, np.inf)))
        if foot == self._planted:
            self.offset[[0, 2]] -= (xz[foot] - prev[foot]).astype(np.float32)
        self._planted = foot
        return foot


def leash_joints(joints: np.ndarray, radius: float = 1.0, speed: float = 0.25,
                 fps: float = 60.0) -> np.ndarray:
    """Offline: the leash over a whole clip of joint positions (T, J, 3)."""
    lead = StageLeash(radius, speed, fps)
    out = np.array(joints, np.float32, copy=True)
    for t in range(len(out)):
        out[t] += lead.update(out[t, 0], out[t])
    return out
