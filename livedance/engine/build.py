"""The one way to make an engine: every setting from a `Config`. The show, replay, render,
`bench dancer`, `bench engine` and eval all build theirs here, so what a benchmark plays
is what the show plays with the same config."""

from __future__ import annotations

import numpy as np

from livedance.config import Config
from livedance.engine.crew import Crew
from livedance.engine.runner import Engine, Output


def build_engine(
    cfg: Config,
    source,
    runtime,
    seed: np.ndarray,
    outputs: list[Output] | None = None,
    seeds: dict[str, np.ndarray] | None = None,
    input_latency_s: float | None = None,
) -> Engine:
    """The engine as [features], [model], [engine] and [output] configure it, reading
    `source` and stepping `runtime` (a FactRuntime), starting from `seed` (and re-seeding
    from `seeds`); `input_latency_s` None: what the source measures."""
    e, o = cfg.engine, cfg.output
    eng = Engine(
        source,
        runtime,
        seed,
        list(outputs or []),
        fps=cfg.features.fps,
        stride=cfg.model.stride,
        input_latency_s=input_latency_s,
        seeds=seeds,
        stride_min=cfg.model.stride_min,
        tempo_range=(cfg.features.tempo_min_bpm, cfg.features.tempo_max_bpm),
    )
    eng.filters.leash.radius = e.stage_radius_m
    eng.motion.crossfade_frames = e.crossfade_frames
    eng.motion.forecast_smoothing = e.forecast_smoothing
    eng.variation_span, eng.variation_bars = e.variation, e.variation_bars
    eng.phrase_changes, eng.section_reseed = e.phrase_changes, e.section_reseed
    eng.sync.enabled = e.beat_sync
    eng.tick_priority = e.realtime_priority
    eng.tick_spin_s = e.tick_spin_ms / 1000.0
    c = eng.controls
    c.latency_offset_ms, c.energy, c.groove = e.latency_offset_ms, e.energy, e.groove
    c.vigour = e.vigour
    c.style = runtime.style or ""
    c.smoothing = o.smoothing == "one_euro"
    c.smoothing_min_cutoff, c.smoothing_beta = o.min_cutoff, o.beta
    if cfg.crew.dancers > 1:
        eng.crew = Crew(eng, cfg.crew, seeds or {})
    return eng
