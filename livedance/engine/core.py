"""The engine's motion state: committed history, the model's forecast, crossfades, and the
pose for any frame of the audio clock.

Frame f of the engine is audio hop f. A model step runs when the committed motion has
reached the current audio frame c: with the music window ending at c (the causal
alignment the model was trained with) it predicts frames c+1..c+N; the first K (the
stride) are committed, the rest stay tentative. The next step's prediction is crossfaded
into the tentative frames it overlaps, so stride > 1 shows no pops: it takes over
within `crossfade_frames` frames whatever the stride. (A blend across the whole overlap
made each shown frame the mean of ~n_pred/stride forecasts: the dance calmed with the
stride a machine could afford, 0.27 m/s of body motion at stride 2, 0.44 at stride 8.)
A prediction with NaN/inf or exploding values is dropped and the dancer is re-seeded.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from livedance.config import EngineConfig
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
# The fastest a joint may turn and the root may travel in one frame (60 FPS) as shown:
# 0.19 % of the CMU dance capture's joint-frames turn faster, 0.1 % of its root steps
# are longer. A predicted rotation near the 9-number output's singular set can flip by
# up to 180 degrees in one frame, and a predicted root can jump 0.7 m: both played as
# pops (and were most of the foot skating measured: PFC 3.5x real dance's -> 1.3x).
MAX_TURN_DEG = 20.0
MAX_STEP_M = 0.06


@dataclass
class Pose:
    frame: int
    positions: np.ndarray  # (24, 3) world, metres
    quats: np.ndarray  # (24, 4) local, x y z w
    trans: np.ndarray  # (3,)
    euler: np.ndarray | None  # (24, 3) local, degrees, extrinsic xyz (TouchDesigner)
    held: bool  # no forecast for this frame: the last available pose was held


@dataclass
class Forecast:
    """A model step's forecast, not yet shown: frames start+1 .. start+n_pred, predicted
    from the input window ending at frame `start` (what the display shows up to then)."""

    start: int
    frames: np.ndarray  # (n_pred, 219), rotations projected
    window: np.ndarray  # (motion_frames, 219): the input it continues
    slow: bool  # the first forecast after a crossfaded re-seed: a longer takeover


KEEP_PAST = 64  # frames the timeline keeps before the committed frame (beat sync reads 60)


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
        self._advance_to(max(start, self.c))
        window = self.history
        self._seed_input = False  # taken: a re-seed from here on is the next one
        pred = self.runtime.predict(window, music)
        if not np.isfinite(pred).all() or np.abs(pred).max() > EXPLODE:
            log.warning("model output was not finite or exploded; re-seeding")
            self.reseed()
            return None
        if self.cfg.frames_per_token > 1:  # tokens of several frames: smooth the seams
            pred = smooth_frames(pred, window[-1])
        pred = smooth_forecast(pred, self.forecast_smoothing)
        trans, rots = from_motion_vector(pred)
        pred = to_motion_vector(trans, rots).astype(np.float32)
        if self.cfg.canonical:
            pred = continue_from(pred, window)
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
        new = _place(new, 0, old_at[[0, 2]], heading(old_at))
        span = self.crossfade_frames + 1 if self.crossfade_frames > 0 else self.n
        if fc.slow:
            span = max(2 * span, self.n)  # a new dance comes in gently
        new = takeover(new, old_at, old_at - old_prev, span)
        new = limit_motion(new, old_prev)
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


def takeover(new: np.ndarray, at: np.ndarray, vel: np.ndarray, span: int) -> np.ndarray:
    """`new` (T, 219) frames from the frame where they take over from a motion that is at
    `at` there, moving by `vel` a frame: the difference in pose and in velocity decays to
    nothing over `span` frames along a cubic (C1: the display neither jumps nor jerks),
    then `new` plays as it is. Rotations are re-projected where blended. (`land` places a
    forecast where the shown dancer stands and faces first, so the root's horizontal
    offset is nothing by then.)"""
    if not len(new):
        return new
    d0 = at - new[0]
    nv = new[1] - new[0] if len(new) > 1 else np.zeros_like(vel)
    v0 = vel - nv  # per frame
    n = min(len(new), span)
    tau = np.arange(n, dtype=np.float32)[:, None] / span
    h00 = 2 * tau**3 - 3 * tau**2 + 1  # cubic Hermite: value 1 -> 0, slope 0 at both ends
    h10 = tau**3 - 2 * tau**2 + tau  # slope 1 -> 0 (in units of the span)
    out = new.copy()
    out[:n] = new[:n] + h00 * d0 + h10 * (v0 * span)
    t2, r2 = from_motion_vector(out[:n])
    out[:n] = to_motion_vector(t2, r2)
    return out.astype(np.float32)


def limit_motion(pred: np.ndarray, last: np.ndarray) -> np.ndarray:
    """`pred` (N, 219) following the frame `last`, with no joint turning more than
    MAX_TURN_DEG in a frame (a faster turn is followed at that rate: a flip becomes a
    quick turn, a one-frame flip is mostly ignored) and no horizontal root step over
    MAX_STEP_M (the excess is taken off that frame and every later one: a jump of the
    root is an error about where the dancer stands, not a move, so it is dropped)."""
    trans, rots = from_motion_vector(pred, project=False)
    t0, r0 = from_motion_vector(last[None], project=False)
    steps = np.diff(np.concatenate([t0, trans]), axis=0)
    h = np.linalg.norm(steps[:, [0, 2]], axis=1)
    over = h > MAX_STEP_M
    if over.any():
        excess = np.where(over, 1.0 - MAX_STEP_M / np.maximum(h, 1e-9), 0.0)[:, None]
        trans = trans.copy()
        trans[:, [0, 2]] -= np.cumsum(excess * steps[:, [0, 2]], axis=0)
    q = matrix_to_quaternion(rots)
    prev = matrix_to_quaternion(r0[0])
    cap = np.radians(MAX_TURN_DEG)
    changed = over.any()
    for i in range(len(q)):
        dot = np.abs(np.sum(prev * q[i], axis=-1))
        angle = 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))
        fast = angle > cap
        if fast.any():
            frac = np.where(fast, cap / np.maximum(angle, 1e-9), 1.0)
            q[i] = slerp(prev, q[i], frac)
            changed = True
        prev = q[i]
    if not changed:
        return pred
    return to_motion_vector(trans, quaternion_to_matrix(q)).astype(np.float32)


def smooth_forecast(pred: np.ndarray, passes: int) -> np.ndarray:
    """`passes` [1, 2, 1] / 4 filters along time over a forecast (its ends held): the
    model's frames tremble about their path (a raw forecast's acceleration is ~3.5x real
    dance's for its speed; 2 passes take it to real dance's ratio, and the default 1, with
    a livelier vigour, keeps the speed), and every tremble would show."""
    x = pred
    for _ in range(passes):
        x = _smooth_121(x, x[0])
    return np.asarray(x, np.float32)


def _smooth_121(x: np.ndarray, before: np.ndarray) -> np.ndarray:
    """One [1, 2, 1] / 4 pass along time, `before` ahead of the first row, the last held."""
    p = np.concatenate([before[None], x, x[-1:]])
    return 0.25 * p[:-2] + 0.5 * p[1:-1] + 0.25 * p[2:]


def smooth_frames(pred: np.ndarray, last: np.ndarray) -> np.ndarray:
    """A [1, 2, 1] / 4 filter along time over the forecast (the committed frame before it
    and the forecast's end held at the edges): a model that predicts two frames per token
    puts a small seam between its tokens, which would otherwise show as a 30 Hz tremble."""
    return _smooth_121(pred, last).astype(np.float32)


def heading(vec: np.ndarray) -> float:
    """Yaw (radians about +y) of the pelvis's facing in a motion vector."""
    return float(np.arctan2(vec[5], vec[11]))  # root rotation column 2: x and z


def _place(x: np.ndarray, k: int, xz: np.ndarray, yaw: float) -> np.ndarray:
    """`x` (T, 219) moved and turned about y so frame k stands at `xz` facing `yaw` (feet
    stay on the floor: y unchanged)."""
    turn = yaw - heading(x[k])
    c, s = np.cos(turn), np.sin(turn)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], np.float32)
    out = x.copy()
    rel = x[:, [0, 2]] - x[k, [0, 2]]
    out[:, 0] = rot[0, 0] * rel[:, 0] + rot[0, 2] * rel[:, 1] + xz[0]
    out[:, 2] = rot[2, 0] * rel[:, 0] + rot[2, 2] * rel[:, 1] + xz[1]
    out[:, 3:12] = (rot @ x[:, 3:12].reshape(-1, 3, 3)).reshape(-1, 9)
    return out


def align_to(seed: np.ndarray, here: np.ndarray) -> np.ndarray:
    """`seed` (T, 219) moved and turned about y so its last frame stands where the motion
    vector `here` stands and faces where it faces."""
    return _place(seed, -1, here[[0, 2]], heading(here))


def continue_from(pred: np.ndarray, history: np.ndarray) -> np.ndarray:
    """A canonical model's forecast placed so its first frame continues the committed
    motion: where the last two frames' root velocity and turn rate lead. A translation-
    and heading-invariant model says how the dancer moves, not where it stands; its first
    frame lands a few cm off (7.7 cm on held-out windows where real motion moves 1.8),
    and those offsets, repeated every step, add up to a glide across the floor."""
    last, prev = history[-1], history[-2]
    xz = 2.0 * last[[0, 2]] - prev[[0, 2]]
    d = heading(last) - heading(prev)
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return _place(pred, 0, xz, heading(last) + d)


class MusicLevel:
    """How loud the music is now against how loud this piece has been: a 1-s mean of the
    input RMS over a reference that follows the louder parts (rises in half a second,
    falls over 30 s). About 1 in the body of a track, ~0.25 in a drumless breakdown, so
    the guard below tells a dancer who gave up from a dancer who calmed with the music.
    Scalar updates per hop: real-time safe."""

    def __init__(self, fps: float) -> None:
        self._fast = 1.0 - np.exp(-1.0 / fps)
        self._rise = 1.0 - np.exp(-1.0 / (0.5 * fps))
        self._fall = 1.0 - np.exp(-1.0 / (30.0 * fps))
        self.now = 0.0
        self.ref = 0.0

    def update(self, rms: float) -> float:
        if not np.isfinite(rms):
            return self.relative
        self.now += (rms - self.now) * self._fast
        k = self._rise if self.now > self.ref else self._fall
        self.ref += (self.now - self.ref) * k
        return self.relative

    @property
    def relative(self) -> float:
        return float(min(1.0, self.now / self.ref)) if self.ref > 1e-4 else 1.0


class Reviver:
    """The runtime guard against a dancer who winds down or goes wild (the second line of
    defence; the model is trained against both): when the motion's speed stays under
    `floor` for `bars` bars, or over `top` (a runaway: faster than any captured dance
    keeps up), a re-seed is due on the next bar line; when it is implausible
    (joints faster than `ceiling` m/s, or the pelvis outside `height` m) for half a
    second, at once. The engine re-seeds with a crossfade from the next named seed and
    counts it. The floor follows the music's level (MusicLevel): full from 0.75 of the
    piece's loud level, none at 0.35 and below, so a breakdown may be danced calmly. When
    the music comes back from such a quiet part (a drop) and the body moves under
    DROP_FLOOR times the floor, the re-seed is due on the next bar line at once: the drop
    is danced from its first bars, not after two bars of a dancer still in the breakdown."""

    QUIET, LOUD = 0.35, 0.75  # music level (relative) where the floor is none / full
    DROP_FLOOR = 2.0  # x floor: the speed a drop wants from its first bar

    def __init__(
        self,
        fps: float,
        floor: float = 0.25,
        bars: float = 2.0,
        ceiling: float = 4.0,
        height: tuple[float, float] = (0.25, 1.6),
        top: float = 2.5,
    ) -> None:
        self.fps, self.floor, self.bars = fps, floor, bars
        self.ceiling, self.height, self.top = ceiling, height, top
        self.low_frames = 0.0
        self.high_frames = 0.0  # ... over `top`
        self.wild_frames = 0.0
        self.due = False  # on the next bar line
        self.urgent = False  # at the next step
        self.count = 0
        self.wild = 0  # how many of the re-seeds were for implausible motion
        self.reason = ""  # why the last re-seed fired: "wild", "drop", "ran away", "wound down"
        self._runaway = False  # the due re-seed is a runaway's
        self._quiet = False  # the music has been quiet since it was last loud
        self._drop = False  # the due re-seed is a drop's

    @classmethod
    def loudness(cls, level: float) -> float:
        """0 at or under the QUIET music level, 1 from the LOUD one, linear between."""
        return min(1.0, max(0.0, (level - cls.QUIET) / (cls.LOUD - cls.QUIET)))

    def floor_at(self, level: float) -> float:
        """The speed floor for a music level (0..1 of the piece's loud level)."""
        return self.floor * self.loudness(level)

    def update(
        self, speed: float, bpm: float, frames: int, pelvis_y: float = 1.0, level: float = 1.0
    ) -> None:
        """After a model step that committed `frames` frames at `speed` (m/s), with the
        music at `level` (MusicLevel.relative)."""
        if self.floor <= 0:
            return
        # Leaky: a moment above the floor takes a moment off, it does not restart the
        # count (a dancer hovering just around the floor would otherwise never count).
        self.low_frames = (
            self.low_frames + frames
            if speed < self.floor_at(level)
            else max(0.0, self.low_frames - 2 * frames)
        )
        self.high_frames = (
            self.high_frames + frames
            if speed > self.top
            else max(0.0, self.high_frames - 2 * frames)
        )
        bar = 4 * 60.0 * self.fps / (bpm if bpm > 0 else 120.0)
        if self.low_frames >= self.bars * bar:
            self.due = True
        if self.high_frames >= self.bars * bar:
            self.due = self._runaway = True
        if level <= self.QUIET:
            self._quiet = True
        elif level >= 0.5 * (self.QUIET + self.LOUD) and self._quiet:  # on its way back
            self._quiet = False
            if speed < self.DROP_FLOOR * self.floor:
                self.due = self._drop = True
        lo, hi = self.height
        bad = speed > self.ceiling or not lo <= pelvis_y <= hi
        self.wild_frames = self.wild_frames + frames if bad else 0.0
        if self.wild_frames >= 0.5 * self.fps:
            self.urgent = True

    def fire(self, bar_line: bool) -> bool:
        """Whether to re-seed now (then the count goes up): urgent ones at once, a wound
        down dancer on a bar line."""
        if not (self.urgent or (self.due and bar_line)):
            return False
        self.reason = (
            "wild"
            if self.urgent
            else "drop"
            if self._drop
            else "ran away"
            if self._runaway
            else "wound down"
        )
        self.wild += self.urgent
        self.due = self.urgent = self._drop = self._runaway = False
        self.low_frames = self.wild_frames = self.high_frames = 0.0
        self.count += 1
        return True


def pose_from_vector(
    vec: np.ndarray,
    frame: int,
    held: bool,
    energy: float = 1.0,
    want_euler: bool = False,
    project: bool = False,
) -> Pose:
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
    return Pose(
        frame,
        pos[0].astype(np.float32),
        quats.astype(np.float32),
        trans[0].astype(np.float32),
        euler,
        held,
    )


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
