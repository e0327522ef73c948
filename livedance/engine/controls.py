"""What OSC and MIDI control can change while the show runs: one dataclass, its defaults
the config's (range-checked where they are set: control/params.py)."""

from __future__ import annotations

from dataclasses import dataclass

from livedance.config import EngineConfig, OutputConfig


@dataclass
class Controls:
    freeze: bool = False
    energy: float = EngineConfig.energy  # the defaults are the config's: one source
    latency_offset_ms: float = EngineConfig.latency_offset_ms
    stride: int = 0  # frames kept per model step; 0 = self-tuning (engine/stride.py)
    reseed: bool = False
    next_phrase: bool = False  # start a phrase (its change) on the next downbeat
    seed_name: str = ""
    style: str = ""  # dance style of a styled model ("" = as loaded)
    smoothing: bool = False  # One Euro on the pose stream (engine/smoothing.py)
    smoothing_min_cutoff: float = OutputConfig.min_cutoff
    smoothing_beta: float = OutputConfig.beta
    groove: float = EngineConfig.groove  # beat accent depth (engine/clock.py BeatSync)
    vigour: float = EngineConfig.vigour  # asked of a model with a vigour input
