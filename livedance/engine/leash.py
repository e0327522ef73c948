"""The stage leash: keeps the dancer's root on the stage. Generated dance wanders (the
model's root translation drifts a little each step, and over minutes that adds up); a
performer has a stage. When the root leaves a circle of `radius` metres around where the
show started, an offset eases it back at `speed` m/s at the edge, faster the further
out it is (+2 m/s per metre beyond), gentle enough to read as the dancer's own travel.
Applied to what is shown (OSC, window, recording), never to the model's own history, so
it does not change what the model predicts."""

from __future__ import annotations

import numpy as np


class StageLeash:
    def __init__(self, radius: float = 1.0, speed: float = 0.25, fps: float = 60.0) -> None:
        self.radius, self.speed, self.fps = float(radius), float(speed), float(fps)
        self.origin: np.ndarray | None = None
        self.offset = np.zeros(3, np.float32)

    def update(self, root: np.ndarray, dt: float | None = None) -> np.ndarray:
        """The offset (3,) to add to every joint of this frame, given its root position."""
        if self.radius <= 0:
            return self.offset
        if self.origin is None:
            self.origin = np.array([root[0], 0.0, root[2]], np.float32)
        dt = 1.0 / self.fps if dt is None else dt
        d = root[[0, 2]] + self.offset[[0, 2]] - self.origin[[0, 2]]
        r = float(np.hypot(d[0], d[1]))
        if r > self.radius and np.isfinite(r):
            # The further out, the faster back: gentle at the edge, firm beyond it.
            excess = r - self.radius
            step = min(excess, (self.speed + 2.0 * excess) * dt)
            self.offset[[0, 2]] -= (step / r) * d
        return self.offset


def leash_joints(
    joints: np.ndarray, radius: float = 1.0, speed: float = 0.25, fps: float = 60.0
) -> np.ndarray:
    """Offline: the leash over a whole clip of joint positions (T, J, 3)."""
    lead = StageLeash(radius, speed, fps)
    out = np.array(joints, np.float32, copy=True)
    for t in range(len(out)):
        out[t] += lead.update(out[t, 0])
    return out
