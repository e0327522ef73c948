"""The dance as the show plays it: a take through the real-time engine (a file source at
real speed, the show's own `open_engine`), or the same engine offline with the show's
timing (a forecast lands `step_latency` after it is asked for), and the held-out music
set both are measured on."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from livedance.audio.demo import DemoTrack
from livedance.audio.filesource import read_audio
from livedance.config import Config
from livedance.features.extractor import track_audio
from livedance.show.harness import close_engine, open_engine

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
    land_frames: list[int]  # live: audio frames from asking for each forecast to its landing
    step_strides: list[int]  # live: the stride each landed step was committed at
    phrase_frames: list[int] = field(default_factory=list)  # audio frames of phrase starts


def held_out_set(
    music_dir: Path | None, piece_s: float = 20.0
) -> tuple[np.ndarray, list[tuple[float, str]], np.ndarray]:
    """A DJ set of music no shipped model trained on, cut hard from piece to piece:
    demo tracks with held-out seeds at 84-138 BPM (the first from 4 bars before its
    breakdown into the drop), and "Vibe Ace" where the music folder has it. Mono float32
    at 48 kHz, the (start s, name) of each piece, and the beat times (s): the demo
    tracks' own, the live tracker's offline for a file."""
    demo = [("house", 84.0, True), ("techno", 138.0, False), ("funk", 100.0, False)]
    demo += [("disco", 118.0, False), ("boom_bap", 92.0, False)]
    pieces: list[tuple[str, np.ndarray, np.ndarray]] = []
    for k, (genre, bpm, brk) in enumerate(demo):
        tr = DemoTrack(genre, seed=1400 + k, bpm=bpm, breakdowns=brk, intro=False)
        bar = 4 * 60.0 / bpm
        if brk:  # from 4 bars before the breakdown (bar 24) into the drop
            a, b = tr.render(36 * bar)
            t0 = 20 * bar
        else:
            a, b = tr.render(piece_s)
            t0 = 0.0
        a = a[int(t0 * SR) :]
        pieces.append((f"demo-{genre} {bpm:.0f} BPM", a, b[b >= t0] - t0))
        vibe = Path(music_dir) / "Kevin_MacLeod_-_Vibe_Ace.ogg" if music_dir else None
        if k == 1 and vibe is not None and vibe.exists():
            a = read_audio(vibe, SR)[int(10 * SR) : int((10 + piece_s) * SR)]
            pieces.append((vibe.stem, a, np.asarray(track_audio(a).beats)))
    t, names, beats = 0.0, [], []
    for name, a, b in pieces:
        names.append((round(t, 2), name))
        beats.append(b[b < len(a) / SR] + t)
        t += len(a) / SR
    audio = np.concatenate([a for _, a, _ in pieces]).astype(np.float32)
    return audio, names, np.concatenate(beats)


def play_show(
    cfg: Config,
    wav: Path,
    seconds: float | None = None,
    realtime: bool = True,
    model: str | Path | None = None,
    step_latency_ms: float = 0.0,
    land_frames: list[int] | None = None,
    step_strides: list[int] | None = None,
) -> ShowTake:
    """The show's engine (`livedance run --input file:WAV`) on `wav`: in real time, or
    offline as fast as possible with forecasts landing `step_latency_ms` after they are
    asked for, or (`land_frames`, a live take's) each after a latency drawn from a live
    run's; `step_strides` (a live take's) plays each step at that take's stride for it.
    Every pose the outputs get is kept."""
    eng, osc = open_engine(cfg, f"file:{wav}", model, [], realtime=realtime)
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
            if land_frames:
                eng.step_latency_draws = np.asarray(land_frames, np.int64)
            if step_strides:
                eng.controls.stride = 0
                eng.stride_plan = np.asarray(step_strides, np.int64)
            eng.run_offline(None if seconds is None else int(seconds * eng.fps))
    finally:
        close_engine(eng, osc)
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
        list(st.land_frames),
        list(st.step_strides),
        list(st.phrase_frames),
    )
