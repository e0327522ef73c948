"""The projection window's frame budget: how big to render and how often, so drawing never
takes the CPU the dancer needs (a software rasteriser renders on the same cores as the
model).

Two knobs, both with hysteresis:
- render scale (`min_scale`..1.0 in steps of 1/8): the stage is drawn at scale x the window
  size and upscaled; the scale goes down when the measured frame time exceeds `share` of
  the frame period and back up when a larger scale would fit with room to spare (judged
  by what frames cost at that scale when it was last used, else by the pixel count);
- frame cap: at most `max_fps`; one step down (60, 30, 20, 15) while the engine is
  pressed (a model step overran its stride's time, a tick had to hold a pose, or even
  the longest stride no longer fits) or while frames overrun
  their share even at the lowest scale; one step up after `recover_s` calm seconds if
  frames would fit at the higher rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

STEP = 0.125
CAPS = (60.0, 30.0, 20.0, 15.0)  # frame caps below the display rate, in order


@dataclass
class FrameBudget:
    max_fps: float = 60.0
    scale: float = 1.0  # the render scale in use
    auto: bool = True  # False: `scale` is fixed (the config's)
    min_scale: float = 0.5
    share: float = 0.6  # of the frame period a frame may take
    recover_s: float = 5.0
    frame_ms: float = 0.0  # smoothed measured frame time (draw + swap) at `scale`
    cap: float = field(init=False)
    scale_changes: int = 0
    cap_changes: int = 0
    _calm_s: float = 0.0
    _over: int = 0
    _under: int = 0
    _seen: dict = field(default_factory=dict)  # scale -> (frame ms, frames since)
    _n: int = 0

    def __post_init__(self) -> None:
        self.max_fps = max(1.0, float(self.max_fps))
        self.cap = self.max_fps
        self.scale = min(1.0, max(self.min_scale, float(self.scale)))

    @property
    def period(self) -> float:
        """Seconds between frames now."""
        return 1.0 / self.cap

    def frame_done(self, ms: float) -> None:
        """After each frame: its draw + swap time in ms at the current scale."""
        self.frame_ms = ms if self.frame_ms <= 0 else self.frame_ms + 0.1 * (ms - self.frame_ms)
        self._n += 1
        self._seen[self.scale] = (self.frame_ms, self._n)
        budget = self.share * 1000.0 / self.cap
        if self.frame_ms > budget and (self.scale > self.min_scale and self.auto):
            self._over += 1
            self._under = 0
            if self._over >= 10:  # a sustained overrun, not one slow frame
                self._set_scale(self.scale - STEP)
        elif self.frame_ms > budget:  # the lowest scale and still over: draw less often
            self._over += 1
            if self._over >= 30:
                self._cap_step(+1)
                self._over = 0
        elif self.auto:
            self._over = 0
            up = min(1.0, self.scale + STEP)
            if up > self.scale and self.predict(up) < 0.8 * budget:
                self._under += 1
                if self._under >= 60:  # a second or more of room
                    self._set_scale(up)
            else:
                self._under = 0

    def predict(self, scale: float) -> float:
        """Frame ms at `scale`: as measured there in the last 600 frames, else from the
        pixel count (the larger of the two: a fixed cost, such as the upscale pass, does
        not shrink with the scale)."""
        model = self.frame_ms * (scale / self.scale) ** 2
        seen = self._seen.get(scale)
        if seen is not None and self._n - seen[1] < 600:
            return max(model, seen[0])
        return model

    def _ladder(self) -> list[float]:
        return [self.max_fps, *[c for c in CAPS if c < self.max_fps]]

    def _cap_index(self) -> int:
        ladder = self._ladder()
        return min(range(len(ladder)), key=lambda k: abs(ladder[k] - self.cap))

    def _cap_step(self, down: int) -> None:
        """One step along the ladder: +1 a lower cap, -1 a higher one."""
        ladder = self._ladder()
        i = self._cap_index()
        j = min(len(ladder) - 1, max(0, i + down))
        if j != i:
            self.cap = ladder[j]
            self.cap_changes += 1

    def _set_scale(self, s: float) -> None:
        s = round(min(1.0, max(self.min_scale, s)) / STEP) * STEP
        if s != self.scale:
            self.frame_ms = 0.0  # measured afresh at the new size
            self.scale = s
            self.scale_changes += 1
        self._over = self._under = 0

    def engine(self, pressed: bool, dt: float) -> None:
        """Every so often (`dt` seconds since the last call): whether the engine is pressed."""
        if pressed:
            self._calm_s = 0.0
            self._cap_step(+1)
            return
        self._calm_s += dt
        i = self._cap_index()
        if self._calm_s >= self.recover_s and i > 0:
            if self.frame_ms < 0.8 * self.share * 1000.0 / self._ladder()[i - 1]:
                self._cap_step(-1)
            self._calm_s = 0.0
