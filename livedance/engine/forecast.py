"""The engine's motion state: committed history, the model's forecast, the takeover, and
the pose vector for any motion time.

Frame f of the engine is audio hop f. A model step runs when the committed motion has
reached the frame the display will be at when the step lands: with the music window
ending at the current frame (the causal alignment the model was trained with) it predicts
the next n_pred frames; `stride` of them are committed, the rest stay tentative. Each
forecast goes through the corrections of `engine.shaping`, in its order, and takes over
from the frame being shown when it lands, so no stride, step time or clock rate makes the
display jump. A prediction with NaN/inf or exploding values is dropped and the dancer is
re-seeded (`engine.guard`).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from livedance.config import EngineConfig
from livedance.engine.guard import broken
from livedance.engine.shaping import (
    align_to,
    heading,
    limit_motion,
    place,
    smooth_forecast,
    smooth_frames,
    takeover,
)
from livedance.motion.kinematics import forward_kinematics
from livedance.motion.vector import from_motion_vector, to_motion_vector

log = logging.getLogger(__name__)


@dataclass
class Forecast:
    """A model step's forecast, not yet shown: frames start+1 .. start+n_pred, predicted
    from the input window ending at frame `start` (what the display shows up to then)."""

    start: int
    frames: np.ndarray  # (n_pred, 219), rotations projected
    window: np.ndarray  # (motion_frames, 219): the input it continues
    slow: bool  # the first forecast after a crossfaded re-seed: a longer takeover


KEEP_PAST = 64  # frames the timeline keeps before the committed frame (beat sync reads 60)
SHAPING_KEPT = 4096  # landed forecasts whose shaping is kept (`MotionState.shaping`)


LATE_SPAN = 2  # takeover frames added per frame a forecast landed late


class MotionState:
    """The dance as the display reads it, and the model's input window.

    The timeline (first frame, frames) holds the recent past and the forecast; it is
    replaced whole, in one assignment, so the tick thread always reads one consistent
    timeline while the model thread works on the next. A forecast predicted from the
    window ending at frame `start` takes over from the frame being shown when it lands
    (`land`), not from `start`: the frames shown until then stay as they were, and the
    new forecast's difference from the shown motion (in pose and in velocity) decays to
    nothing over the takeover (`takeover`). So a step that lands late, a clock that runs
    fast, or a stride longer than the forecasts' overlap never makes the display jump."""

    def __init__(self, runtime, seed: np.ndarray, stride: int = 4) -> None:
        self.runtime = runtime
        cfg = runtime.config
        self.cfg = cfg
        self.m = cfg.motion_frames
        self.n = cfg.n_pred
        self.stride = stride
        self.crossfade_frames = EngineConfig.crossfade_frames  # the takeover's length
        self.forecast_smoothing = EngineConfig.forecast_smoothing  # [1, 2, 1] passes
        self._slow_blend = False  # the next forecast takes over slowly (after a re-seed)
        self._seed_input = False  # the input window is a re-seed's, not the timeline's
        self.seed = np.asarray(seed[-self.m :], dtype=np.float32)
        self.history = self.seed.copy()  # the model's input window: frames c-M+1 .. c
        self.c = -1  # the last committed frame: the next forecast continues from here
        self._tl: tuple[int, np.ndarray] = (self.c - self.m + 1, self.history.copy())
        self.steps = 0
        self.reseeds = 0
        self.late_frames = 0  # frames forecasts landed after their start was shown, summed
        self.speed = 0.0  # mean joint speed of the frames committed lately (m/s, smoothed)
        self.pelvis_y = 1.0  # height of the last committed frame's pelvis (m)
        # How far the engine moved each landed forecast (the last SHAPING_KEPT): the
        # placement (root moved, m, and turned, degrees, at its first frame) and the
        # takeover with the motion limit (mean joint distance over its frames, m)
        self.shaping: deque[tuple[float, float, float]] = deque(maxlen=SHAPING_KEPT)

    @property
    def stride(self) -> int:
        return self._stride

    @stride.setter
    def stride(self, k: int) -> None:
        self._stride = int(min(max(k, 1), self.runtime.config.n_pred))

    @property
    def tentative(self) -> np.ndarray:
        """The forecast frames after the committed frame c."""
        first, frames = self._tl
        return frames[max(self.c + 1 - first, 0) :]

    @property
    def end(self) -> int:
        """The last frame the timeline holds."""
        first, frames = self._tl
        return first + len(frames) - 1

    def reseed(self, seed: np.ndarray | None = None, crossfade: bool = False) -> None:
        """Restart from a seed motion, placed where the dancer stands now and turned to
        face where the dancer faces. `crossfade` keeps the motion being shown: the seed
        becomes the model's input window only, and the next forecast (from the seed) takes
        over from the shown motion slowly. Without it the seed shows at once (a broken
        prediction: nothing worth keeping)."""
        s = np.array(seed[-self.m :] if seed is not None else self.seed, dtype=np.float32)
        here = self.history[-1]
        if np.isfinite(here).all():
            s = align_to(s, here)
        keep = crossfade and np.isfinite(self._tl[1]).all()
        self.history = s
        self._seed_input = bool(keep)
        if not keep:
            self._tl = (self.c - self.m + 1, s.copy())
        self._slow_blend = bool(keep)
        self.reseeds += 1

    def recentre(self) -> None:
        """Move the dance so the root stands over the stage origin now (x = z = 0): a
        crew's dancer dances about its place in the formation, whatever its seed's
        start."""
        off = self.history[-1, [0, 2]].copy()
        self.history = self.history.copy()
        self.history[:, [0, 2]] -= off
        first, frames = self._tl
        frames = frames.copy()
        frames[:, [0, 2]] -= off
        self._tl = (first, frames)
        self.seed = self.seed.copy()
        self.seed[:, [0, 2]] -= self.seed[-1, [0, 2]]

    def follow(self, other: MotionState) -> None:
        """Take on another dancer's motion as it stands (a crew's dancer going free starts
        from the motion it was shown dancing)."""
        self.history = other.history.copy()
        self.c = other.c
        first, frames = other._tl
        self._tl = (first, frames.copy())
        self.stride = other.stride
        self._seed_input = False

    def needs_step(self, lands_at: float) -> bool:
        """Whether to ask for a forecast now, given the motion time the display will have
        reached when it lands: it must land before the display leaves the committed
        frames."""
        return lands_at >= self.c

    def start_for(self, lands_at: float) -> int:
        """The frame a forecast asked for now continues from: the committed frame, or the
        frame the display will be at when it lands if that is later (a step that fell
        behind: the frames until then are shown as they were forecast)."""
        return max(self.c, int(math.floor(lands_at)))

    def step(self, music: np.ndarray, start: int, shown_at: float | None = None) -> None:
        """One model step, landing at once: `predict` then `land` (offline, and tests)."""
        fc = self.predict(music, start)
        if fc is not None:
            self.land(fc, float(start) if shown_at is None else shown_at)

    def predict(self, music: np.ndarray, start: int) -> Forecast | None:
        """The forecast from the input window advanced to `start` (>= c); None if the model
        broke (then the dancer was re-seeded)."""
        window = self.prepare(start)
        return self.finish(self.runtime.predict(window, music), window)

    def prepare(self, start: int) -> np.ndarray:
        """The model's input window advanced to `start` (>= c): what a step continues (a
        crew steps every dancer's in one batched run, then `finish`es each)."""
        self._advance_to(max(start, self.c))
        self._seed_input = False  # taken: a re-seed from here on is the next one
        return self.history

    def finish(self, pred: np.ndarray, window: np.ndarray) -> Forecast | None:
        """The forecast from the model's output `pred` for `window` (from `prepare`)."""
        if broken(pred):
            log.warning("model output was not finite or exploded; re-seeding")
            self.reseed()
            return None
        if self.cfg.frames_per_token > 1:  # tokens of several frames: smooth the seams
            pred = smooth_frames(pred, window[-1])
        pred = smooth_forecast(pred, self.forecast_smoothing)
        trans, rots = from_motion_vector(pred)
        pred = to_motion_vector(trans, rots).astype(np.float32)
        slow, self._slow_blend = self._slow_blend, False
        return Forecast(self.c, pred, window, slow)

    def land(self, fc: Forecast, shown_at: float) -> None:
        """Put a forecast on the timeline with the display at motion time `shown_at`: it
        takes over from the first frame not yet shown (after floor(shown_at)), and the
        committed frame moves `stride` frames past its start (or to the display)."""
        first, frames = self._tl
        s = max(fc.start + 1, int(math.floor(shown_at)) + 1)  # the first frame replaced
        self.late_frames += s - fc.start - 1
        s = min(s, fc.start + self.n)  # landed after its whole span: its last frame, held
        new = fc.frames[s - fc.start - 1 :]
        old_at = self._frame(s, first, frames)
        old_prev = self._frame(s - 1, first, frames)
        if s - 1 > self.end:
            old_prev = old_at  # the display was holding: no velocity to carry on
        # Where the dancer stands and faces is the shown motion's, not the forecast's: the
        # forecast is turned about y and moved so it starts there (a forecast lands tens
        # of cm off and turned; decaying that glided the dancer across the floor and
        # spun the pelvis at the 20-degree-a-frame limit), and its own steps and turns
        # carry on from there. The stage leash keeps the root on stage.
        raw0 = new[0]
        new = place(new, 0, old_at[[0, 2]], heading(old_at))
        placed = new
        span = self.crossfade_frames + 1 if self.crossfade_frames > 0 else self.n
        late = s - fc.start - 1
        if late > 0 and self.crossfade_frames > 0:
            # Landed late, the forecast is cut in where the dancer would be `late` frames
            # on: its gap to the pose shown grows with the dance's speed, so the takeover
            # takes longer (a fast dancer's late takeovers read as pops at 8 frames).
            span = min(span + LATE_SPAN * late, self.n)
        if fc.slow:
            span = max(2 * span, self.n)  # a new dance comes in gently
        new = takeover(new, old_at, old_at - old_prev, span)
        new = limit_motion(new, old_prev)
        self._note_shaping(raw0, placed, new)
        keep = frames[: max(s - first, 0)]
        if len(keep) < s - first:  # the display ran past the old forecast: it held there
            keep = np.concatenate([keep, np.repeat(keep[-1:], s - first - len(keep), 0)])
        timeline = np.concatenate([keep, new])
        c = max(fc.start + self.stride, s - 1)
        # The model's next input: the window this forecast continued, then the frames
        # committed after it as the display shows them.
        committed = timeline[fc.start + 1 - first : c + 1 - first]
        if not self._seed_input:  # (a re-seed since the step began keeps its window)
            self.history = np.concatenate([fc.window, committed])[-self.m :]
        cut = max(min(c, s - 1) - KEEP_PAST - first, 0)
        self._tl = (first + cut, timeline[cut:])  # one assignment: the tick sees either
        k = c - self.c
        self.c = c
        self.steps += 1
        self._track_speed(max(k, 1))

    def _note_shaping(self, raw0: np.ndarray, placed: np.ndarray, shown: np.ndarray) -> None:
        moved = float(np.linalg.norm(placed[0, [0, 2]] - raw0[[0, 2]]))
        turn = math.degrees(heading(placed[0]) - heading(raw0))
        turn = abs((turn + 180.0) % 360.0 - 180.0)
        both = np.concatenate([placed, shown])
        trans, rots = from_motion_vector(both, project=False)
        pos, _ = forward_kinematics(rots, trans)
        n = len(placed)
        changed = float(np.linalg.norm(pos[n:] - pos[:n], axis=-1).mean())
        self.shaping.append((moved, turn, changed))

    def _track_speed(self, k: int) -> None:
        trans, rots = from_motion_vector(self.history[-k - 1 :], project=False)
        pos, _ = forward_kinematics(rots, trans)
        # The root's drift across the floor is not dancing (and the stage leash hides it):
        # the guard measures the body's own motion, the horizontal root path left out.
        pos[:, :, [0, 2]] -= pos[:, :1, [0, 2]]
        v = float(np.linalg.norm(np.diff(pos, axis=0), axis=-1).mean()) * self.cfg.fps
        a = min(1.0, k / 30.0)  # about half a second of smoothing whatever the stride
        self.speed += (v - self.speed) * a
        self.pelvis_y = float(pos[-1, 0, 1])

    def _advance_to(self, frame: int) -> None:
        """The input window moved on to `frame`: the timeline's frames up to there (the
        last one held where it ends). A re-seed's window is placed there instead."""
        need = frame - self.c
        if need <= 0:
            return
        first, frames = self._tl
        if self._seed_input:  # the seed stands for the dancer now, wherever that is
            self.history = align_to(self.history, self._frame(frame, first, frames))
        else:
            rows = np.clip(np.arange(self.c + 1, frame + 1) - first, 0, len(frames) - 1)
            self.history = np.concatenate([self.history, frames[rows]])[-self.m :]
        self.c = frame

    @staticmethod
    def _frame(f: int, first: int, frames: np.ndarray) -> np.ndarray:
        return frames[min(max(f - first, 0), len(frames) - 1)]

    def vector_at_time(self, t: float) -> tuple[np.ndarray, bool, bool]:
        """The motion vector at fractional motion time `t` (linear between frames), whether
        it was held, and whether it is a blend (its rotations then need projecting)."""
        tl = self._tl  # one read: the model thread may replace it meanwhile
        i0 = int(np.floor(t))
        w = t - i0
        v0, held = self._at(tl, i0)
        if w < 1e-3:
            return v0, held, False
        v1, held1 = self._at(tl, i0 + 1)
        if held1:
            return v0, held, False
        return (1.0 - w) * v0 + w * v1, held, True

    def frames_around_now(self, back: int = 12) -> tuple[int, np.ndarray]:
        """(motion frame of the first row, the last `back` committed frames followed by the
        forecast): what beat sync looks at."""
        first, frames = self._tl
        i = max(self.c - back + 1 - first, 0)
        return first + i, frames[i:]

    def vector_at(self, frame: int) -> tuple[np.ndarray, bool]:
        """The motion vector for `frame` and whether it had to be held."""
        return self._at(self._tl, frame)

    @staticmethod
    def _at(tl: tuple[int, np.ndarray], frame: int) -> tuple[np.ndarray, bool]:
        first, frames = tl
        i = frame - first
        if i >= len(frames):
            return frames[-1], True
        return frames[max(i, 0)], False
