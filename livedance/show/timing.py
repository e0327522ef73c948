"""The show's timing on this machine now, for offline runs that play as the show plays
(`render` and `bench dancer`'s `auto`): a short real-time take through the show's own
engine, its settled stride and each step's ask-to-land delay."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf

from livedance.audio.demo import DemoTrack
from livedance.config import Config
from livedance.show.harness import close_engine, open_engine

SHOW_TIMING_S = 12.0  # seconds of real time the show is timed by


@dataclass
class ShowTiming:
    strides: list[int]  # the stride at each tick
    land_frames: list[int]  # audio frames from asking for each forecast to its landing

    @property
    def stride(self) -> int:
        """The stride the take settled at: the median over its second half (0: none)."""
        s = self.strides[len(self.strides) // 2 :]
        return int(np.median(s)) if s else 0

    def latency_ms(self, fps: float) -> float:
        """The median ask-to-land delay in ms (0: no step landed)."""
        return float(np.median(self.land_frames)) * 1000.0 / fps if self.land_frames else 0.0


def show_timing(
    model: str | Path | None, cfg: Config, seconds: float = SHOW_TIMING_S
) -> ShowTiming:
    """The show (`livedance run --input file:...`: the self-tuning stride, the model where
    the show runs it) for `seconds` in real time on held-out demo music, no outputs."""
    track = DemoTrack("funk", seed=1090, bpm=112.0)
    audio, _ = track.render(seconds + 1)
    with tempfile.TemporaryDirectory() as td:
        wav = Path(td) / "timing.wav"
        sf.write(wav, audio, track.sample_rate)
        eng, osc = open_engine(cfg, f"file:{wav}", model, [], realtime=True)
        strides: list[int] = []
        eng.outputs.append(lambda _pose, e: strides.append(e.motion.stride))
        try:
            eng.run(seconds)
        finally:
            close_engine(eng, osc)  # (its model process ended and reaped: no zombie)
    return ShowTiming(strides, list(eng.stats.land_frames))
