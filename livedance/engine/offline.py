"""The live engine run offline, as fast as possible, on a file or samples: what `render`
writes and what `bench dancer` measures is what the show plays (stride, beat sync,
crossfades, the low-energy guard, the stage leash), frame for frame."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from livedance.audio.source import ArraySource
from livedance.config import Config
from livedance.engine.build import build_engine
from livedance.engine.pose import Pose
from livedance.engine.runner import Engine
from livedance.motion.motion import SmplMotion
from livedance.motion.rotations import quaternion_to_matrix


@dataclass
class Take:
    positions: np.ndarray  # (T, 24, 3) joints as shown (world, metres)
    quats: np.ndarray  # (T, 24, 4) local rotations, x y z w
    trans: np.ndarray  # (T, 3) root as shown
    fps: float
    revivals: int  # re-seeds by the low-energy guard
    stride: int
    # medians over the landed forecasts of how far the engine moved them (MotionState
    # .shaping): placement (root moved cm, turned degrees), takeover + limit (cm per joint)
    shaping: dict | None = None
    phrase_frames: list[int] = field(default_factory=list)  # the phrase starts' frames
    sections: int = 0  # ... how many of them section changes

    def motion(self) -> SmplMotion:
        return SmplMotion(quaternion_to_matrix(self.quats), self.trans, self.fps)


def latency_frames(ms: float, fps: float) -> int:
    """A step latency in audio frames (rounded up: a forecast is never usable early)."""
    return int(np.ceil(ms * fps / 1000.0 - 1e-9)) if ms > 0 else 0


def play(engine: Engine, frames: int | None = None) -> Take:
    """Run `engine` offline (its source as fast as possible) and keep every pose."""
    poses: list[Pose] = []
    engine.outputs.append(lambda pose, _eng: poses.append(pose))
    engine.run_offline(frames)
    if not poses:
        empty = np.zeros((0, 24, 3), np.float32)
        return Take(
            empty,
            np.zeros((0, 24, 4), np.float32),
            np.zeros((0, 3), np.float32),
            engine.fps,
            0,
            engine.stride_now(),
        )
    return Take(
        np.array([p.positions for p in poses]),
        np.array([p.quats for p in poses]),
        np.array([p.trans for p in poses]),
        engine.fps,
        engine.stats.revivals,
        engine.stride_now(),
        shaping_summary(engine),
        list(engine.stats.phrase_frames),
        engine.stats.sections,
    )


def shaping_summary(engine: Engine) -> dict:
    """How far the engine's shaping moved the forecasts it landed (medians and p90s)."""
    sh = np.array(engine.motion.shaping, np.float64).reshape(-1, 3)
    if not len(sh):
        return {}
    med, p90 = np.median(sh, axis=0), np.percentile(sh, 90, axis=0)
    return {
        "forecasts": len(sh),
        "placement_moved_cm": round(100 * float(med[0]), 2),
        "placement_turned_deg": round(float(med[1]), 2),
        "takeover_changed_cm": round(100 * float(med[2]), 2),
        "takeover_changed_cm_p90": round(100 * float(p90[2]), 2),
    }


def dance(
    runtime,
    audio: np.ndarray,
    seed: np.ndarray,
    cfg: Config | None = None,
    sample_rate: int | None = None,
    seeds: dict[str, np.ndarray] | None = None,
    stride: int | None = None,
    frames: int | None = None,
    style: str = "",
    step_latency_ms: float = 0.0,
    land_frames: list[int] | tuple[int, ...] | None = None,
) -> Take:
    """The engine's dance to `audio` (mono samples at `sample_rate`, None: [audio]
    sample_rate), offline, as `cfg` (None: the defaults) configures the show; `stride`
    None: [model] stride (0, self-tuning, is OFFLINE_STRIDE offline); `style` "": the
    runtime's. Each forecast lands `step_latency_ms` after it is asked for, as a live step
    lands after its compute time (0: at once); with `land_frames` (a live run's
    `stats.land_frames`) after a latency drawn from those, seeded."""
    cfg = cfg or Config()
    if stride is not None:
        cfg = replace(cfg, model=replace(cfg.model, stride=stride))
    if style:
        runtime.set_style(style)
    src = ArraySource(audio, sample_rate or cfg.audio.sample_rate)
    eng = build_engine(cfg, src, runtime, seed, seeds=seeds)
    eng.step_latency_frames = latency_frames(step_latency_ms, cfg.features.fps)
    if land_frames:
        eng.step_latency_draws = np.asarray(land_frames, np.int64)
    return play(eng, frames)
