"""Self-tuning stride: how many of the model's predicted frames each step keeps, chosen
from how long steps take on this machine, now.

A step every K frames leaves the model thread K/fps seconds per step; a stride is
affordable when the recent step time (p95 of the last steps, so one stall does not count)
times a margin fits in it, which also caps the model's share of a core at 1/margin (the
tick, audio and window threads need the rest). The smallest affordable stride at or above
`lo` is the target. Moving up (slower machine) happens at once; moving down (the machine
got freer) only after the smaller stride has stayed affordable, with more margin, for
`settle_s` seconds: hysteresis, so a stride does not flap between two values.
"""

from __future__ import annotations

from collections import deque

import numpy as np

# A shorter stride must fit this much more than the margin, for settle_s, before the
# tuner takes it (no flapping; a change is smooth either way: the takeover). At 1.25 a
# show whose steps fit stride 4 nineteen times in twenty stayed at 5.
DOWN_MARGIN = 1.1
OFFLINE_STRIDE = 4  # offline runs (render, bench) are deterministic: a fixed stride


class StrideTuner:
    def __init__(
        self,
        fps: float,
        n_pred: int,
        lo: int = 1,
        margin: float = 2.0,
        window: int = 40,
        settle_s: float = 3.0,
    ) -> None:
        self.fps, self.n_pred = fps, n_pred
        self.lo = max(1, min(lo, n_pred))
        self.margin, self.settle_s = margin, settle_s
        self.times: deque[float] = deque(maxlen=window)
        self.stride = self.lo
        self.start = self.lo  # what the warm-up chose
        self.changes = 0
        self._down_s = 0.0  # how long a smaller stride has looked affordable

    def affordable(self, step_ms: float, margin: float | None = None) -> int:
        """The smallest stride (lo..n_pred) whose time per step fits `step_ms`."""
        budget = step_ms * (margin or self.margin) * self.fps / 1000.0  # frames
        return int(min(self.n_pred, max(self.lo, np.ceil(budget - 1e-9))))

    def warmup(self, step_ms: list[float]) -> int:
        """The starting stride from steps timed before the show."""
        self.times.extend(step_ms)
        self.stride = self.start = self.affordable(float(np.median(step_ms)))
        return self.stride

    def strained(self) -> bool:
        """Short of CPU: even the longest stride no longer fits (steps slower than the
        frames they make)."""
        return (
            bool(self.times)
            and self.stride == self.n_pred
            and self.times[-1] * self.fps / 1000.0 > self.stride
        )

    def over_budget(self) -> bool:
        """Even the longest stride does not fit the recent steps with the margin (a crew
        then falls back to one forecast before frames are held)."""
        if not self.times:
            return False
        recent = float(np.percentile(self.times, 95))
        return recent * self.margin * self.fps / 1000.0 > self.n_pred

    def update(self, step_ms: float) -> int:
        """After each step: the stride to use from now on."""
        self.times.append(step_ms)
        recent = float(np.percentile(self.times, 95))
        want = self.affordable(recent)
        if want > self.stride:
            self.stride, self._down_s = want, 0.0
            self.changes += 1
        elif self.affordable(recent, self.margin * DOWN_MARGIN) < self.stride:
            self._down_s += self.stride / self.fps
            if self._down_s >= self.settle_s:
                self.stride -= 1
                self._down_s = 0.0
                self.changes += 1
        else:
            self._down_s = 0.0
        return self.stride
