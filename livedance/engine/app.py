"""Assemble and run a show from a config: `livedance run` and `livedance demo`."""

from __future__ import annotations

import logging
import signal
import sys
import threading
import time

import numpy as np

from livedance.config import Config

log = logging.getLogger(__name__)


def build_engine(cfg: Config, input_spec: str, model: str | None, targets: list[str],
                 realtime: bool = True):
    from livedance.audio.select import open_source
    from livedance.engine.outputs import OscOutput
    from livedance.engine.runner import Engine
    from livedance.model.defaults import DEFAULT_SEED, default_model_path, load_seed, seed_names
    from livedance.model.runtime import FactRuntime
    from livedance.osc.sender import OscOut, parse_target

    rt = FactRuntime(model or cfg.model.path or default_model_path(), cfg.model.provider)
    rt.check_features(cfg.features.fps)
    seeds = {n: load_seed(n) for n in seed_names()}
    seed = seeds.get(cfg.model.seed_motion or DEFAULT_SEED)
    if seed is None:
        from livedance.errors import InputError

        raise InputError(f"[model] seed_motion {cfg.model.seed_motion!r}: no such seed; "
                         f"seeds: {', '.join(seeds)}")
    source = open_source(input_spec, cfg.audio.sample_rate, realtime=realtime,
                         block_size=cfg.audio.block_size, channels=cfg.audio.channels or None)
    osc = OscOut([parse_target(t, cfg.osc.profile) for t in targets])
    eng = Engine(source, rt, seed, [OscOutput(osc)], fps=cfg.engine.fps,
                 stride=cfg.model.stride, seeds=seeds)
    eng.controls.latency_offset_ms = cfg.engine.latency_offset_ms
    eng.controls.energy = cfg.engine.energy
    return eng, osc


def run_show(cfg: Config, input_spec: str, model: str | None, targets: list[str],
             duration: float | None, quiet: bool = False) -> dict:
    from livedance.osc.control import ControlServer

    eng, osc = build_engine(cfg, input_spec, model, targets)
    ctl = None
    if cfg.osc.control_port:
        ctl = ControlServer(eng.controls, cfg.osc.control_port, host=cfg.osc.control_host,
                            allow=cfg.osc.control_allow, seeds=list(eng.seeds),
                            max_stride=eng.runtime.config.n_pred).start()
    stop = threading.Event()

    def on_signal(signum, frame) -> None:  # noqa: ANN001
        stop.set()
        eng.stop()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    status = None
    if not quiet:
        status = threading.Thread(target=_status_line, args=(eng, stop), daemon=True)
        status.start()
    try:
        eng.run(duration)
    finally:
        stop.set()
        for s, h in old.items():
            signal.signal(s, h)
        if ctl:
            ctl.stop()
        osc.close()
        if not quiet:
            print(file=sys.stderr)
    st = eng.stats
    iv = np.array(st.tick_intervals_ms) if st.tick_intervals_ms else np.zeros(1)
    return {"ticks": st.ticks, "dropped_ticks": st.dropped_ticks, "held": st.held_frames,
            "model_steps": eng.motion.steps, "tick_ms_p99": float(np.percentile(iv, 99))}


def _status_line(eng, stop: threading.Event) -> None:  # noqa: ANN001
    last_t, last_ticks = time.monotonic(), 0
    tty = sys.stderr.isatty()
    while not stop.wait(1.0):
        now = time.monotonic()
        st = eng.stats
        fps = (st.ticks - last_ticks) / (now - last_t)
        last_t, last_ticks = now, st.ticks
        src = eng.source.status()
        line = (f"fps {fps:5.1f} | bpm {eng.ex.beat.bpm:5.1f} | latency "
                f"{eng.latency_frames() * 1000 / eng.fps:4.0f} ms | dropped {st.dropped_ticks}"
                f" | held {st.held_frames} | steps {eng.motion.steps}"
                + (f" | {src.message}" if src.lost else ""))
        print(("\r" + line) if tty else line, end="" if tty else "\n", file=sys.stderr,
              flush=True)
