"""Output smoothing: the One Euro filter (Casiez, Roussel, Vogel, CHI 2012) on the pose
stream, trading jitter for lag the way pose-feed users (MediaPipe, VSeeFace) know it.

Per channel, an exponential low-pass whose cutoff rises with the signal's (filtered)
speed: `cutoff = min_cutoff + beta * |dx/dt|`. Slow motion is smoothed hard (little
jitter), fast motion follows closely (little lag). Applied to the root translation and to
each joint's local quaternion (sign-continuous: q and -q are the same rotation, so each
new quaternion is flipped to the side of the last before filtering; renormalised after).
Vectorised over all channels; no allocation beyond a few small arrays per tick.
"""

from __future__ import annotations

import math

import numpy as np


class OneEuro:
    def __init__(
        self, fps: float, min_cutoff: float = 1.0, beta: float = 0.05, d_cutoff: float = 1.0
    ) -> None:
        self.dt = 1.0 / fps
        self.min_cutoff, self.beta, self.d_cutoff = min_cutoff, beta, d_cutoff
        self.x: np.ndarray | None = None
        self.dx: np.ndarray | None = None

    def _alpha(self, cutoff: np.ndarray | float) -> np.ndarray | float:
        tau = 1.0 / (2.0 * math.pi * cutoff)
        return 1.0 / (1.0 + tau / self.dt)

    def reset(self) -> None:
        self.x = self.dx = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, np.float64)
        if self.x is None:
            self.x, self.dx = x.copy(), np.zeros_like(x)
            return x.copy()
        a_d = self._alpha(self.d_cutoff)
        self.dx += a_d * ((x - self.x) / self.dt - self.dx)
        a = self._alpha(self.min_cutoff + self.beta * np.abs(self.dx))
        self.x += a * (x - self.x)
        return self.x.copy()

    def lag_ms(self) -> float:
        """The filter's delay on slow motion (its time constant at min_cutoff): the
        latency it adds, at most."""
        return 1000.0 / (2.0 * math.pi * self.min_cutoff)


class PoseSmoother:
    """One Euro on root translation (3) and local quaternions (24 x 4)."""

    def __init__(self, fps: float, min_cutoff: float = 1.0, beta: float = 0.05) -> None:
        self.trans = OneEuro(fps, min_cutoff, beta)
        self.quat = OneEuro(fps, min_cutoff, beta)
        self._last_q: np.ndarray | None = None

    def set(self, min_cutoff: float | None = None, beta: float | None = None) -> None:
        for f in (self.trans, self.quat):
            if min_cutoff is not None:
                f.min_cutoff = float(min_cutoff)
            if beta is not None:
                f.beta = float(beta)

    def lag_ms(self) -> float:
        return self.trans.lag_ms()

    def __call__(self, trans: np.ndarray, quats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(quats, np.float64)
        if self._last_q is not None:  # sign continuity
            flip = np.sum(q * self._last_q, axis=-1) < 0
            q = np.where(flip[:, None], -q, q)
        self._last_q = q
        qs = self.quat(q)
        qs /= np.linalg.norm(qs, axis=-1, keepdims=True)
        return self.trans(trans), qs
