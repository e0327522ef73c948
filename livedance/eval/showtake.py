"""The dance as the show plays it: a take through the real-time engine (a file source at
real speed, the show's own `build_engine`), or the same engine offline with the show's
timing (a forecast lands `step_latency` after it is asked for), and the held-out music
set both are measured on."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from livedance.audio.demo import DemoTrack
from livedance.audio.filesource import read_audio
from livedance.config import Config

SR = 48000


@dataclass
class ShowTake:
    positions: np.ndarray  # (T, 24, 3) joints as shown, one row per output tick
    fps: float
    stride: list[int]  # the stride at each tick
    held: int
    dropped: int
    steps: int
    step_ms_p50: float
    late_frames: int  # frames forecasts landed after their start was shown, summed
    revivals: int


def held_out_set(music_dir: Path | None, piece_s: float = 20.0) -> tuple[np.ndarray, list[str]]:
    """A DJ set of music no shipped model trained on, cut hard from piece to piece:
    demo tracks with held-out seeds at 84-138 BPM (one with its breakdown), and "Vibe Ace"
    and the Brahms where the music folder has them. Mono float32 at 48 kHz."""
    parts: list[tuple[str, np.ndarray]] = []
    demo = [("house", 84.0, True), ("techno", 138.0, False), ("funk", 100.0, False)]
    demo += [("disco", 118.0, False), ("boom_bap", 92.0, False)]
    files = ["Kevin_MacLeod_-_Vibe_Ace.ogg"]
    for k, (genre, bpm, brk) in enumerate(demo):
        tr = DemoTrack(genre, seed=1400 + k, bpm=bpm, breakdowns=brk, intro=False)
        bar = 4 * 60.0 / bpm
        if brk:  # from 4 bars before the breakdown (bar 24) into the drop
            a, _ = tr.render(36 * bar)
            a = a[int(20 * bar * SR) :]
        else:
            a, _ = tr.render(piece_s)
        parts.append((f"demo-{genre} {bpm:.0f} BPM", a[: int(max(piece_s, len(a) / SR) * SR)]))
        if k == 1 and music_dir is not None:
            for f in files:
                p = Path(music_dir) / f
                if p.exists():
                    a = read_audio(p, SR)
                    parts.append((p.stem, a[int(10 * SR) : int((10 + piece_s) * SR)]))
    return np.concatenate([a for _, a in parts]).astype(np.float32), [n for n, _ in parts]


def play_show(
    cfg: Config,
    wav: Path,
    seconds: float | None = None,
    realtime: bool = True,
    model: str | Path | None = None,
    step_latency_ms: float = 0.0,
) -> ShowTake:
    """The show's engine (`livedance run --input file:WAV`) on `wav`: in real time, or
    offline as fast as possible with forecasts landing `step_latency_ms` after they are
    asked for. Every pose the outputs get is kept."""
    from livedance.show import build_engine

    eng, osc = build_engine(cfg, f"file:{wav}", model, [], realtime=realtime)
    rows: list[np.ndarray] = []
    strides: list[int] = []

    def keep(pose, engine) -> None:
        rows.append(pose.positions.copy())
        strides.append(engine.motion.stride)

    eng.outputs.append(keep)
    try:
        if realtime:
            eng.run(seconds)
        else:
            eng.step_latency_frames = int(round(step_latency_ms * eng.fps / 1000.0))
            eng.run_offline(None if seconds is None else int(seconds * eng.fps))
    finally:
        osc.close()
    st = eng.stats
    return ShowTake(
        np.array(rows, np.float32).reshape(-1, 24, 3),
        float(eng.fps),
        strides,
        st.held_frames,
        st.dropped_ticks,
        eng.motion.steps,
        float(np.median(st.step_ms)) if st.step_ms else 0.0,
        eng.motion.late_frames,
        st.revivals,
    )
