"""`livedance bench dancer`: the quality report of a dancer model, measured on held-out
music and motion, with baselines measured the same way, long-run behaviour and
music-following.

Held out from the default model's training: motion clips 05_15 and 05_16, demo tracks
with seeds >= 1000 and "Vibe Ace". Real dance for FID is all CMU subject 05 dance clips.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from livedance.eval.metrics import beat_align, evaluate, motion_beats
from livedance.motion.leash import leash_joints
from livedance.motion.motion import SmplMotion
from livedance.motion.skeleton import SMPL_PARENTS

FPS = 60
SR = 48000


def _features(audio: np.ndarray, with_beats: bool = False):  # noqa: ANN202
    """(T, 35) features; with_beats: also the tracker's beat phase and BPM per frame (what
    the live engine's beat sync follows)."""
    from livedance.features.extractor import FeatureExtractor

    ex = FeatureExtractor(SR, FPS)
    hop = ex.hop
    feats, phase, bpm, count = [], [], [], []
    for i in range(0, len(audio) - hop + 1, hop):
        feats.append(ex.process(audio[i:i + hop]).copy())
        phase.append(ex.beat.phase)
        bpm.append(ex.beat.bpm)
        count.append(ex.beat.beat_index)
    feats = np.array(feats, dtype=np.float32)
    return (feats, np.array(phase), np.array(bpm), np.array(count)) if with_beats else feats


def _generate(runtime, feats, seed: np.ndarray, frames: int,  # noqa: ANN001
              stride: int) -> np.ndarray:
    """Stride 1: the paper's loop (`livedance.model.generate`). Stride > 1: exactly what
    the live engine does (its MotionState: forecast, stride, crossfades); given
    (feats, phase, bpm), with the engine's beat sync too."""
    sync = None
    if isinstance(feats, tuple):
        from livedance.engine.core import BeatSync

        feats, phase, bpm, count = feats
        sync = BeatSync(FPS)
    if stride == 1:
        from livedance.model.generate import generate

        vec = generate(runtime, feats, seed, frames, stride=1)
        return SmplMotion.from_vector(vec, FPS).joints()
    from livedance.engine.core import MotionState
    from livedance.train.data import audio_window

    state = MotionState(runtime, seed, stride)
    out = np.empty((frames, runtime.config.motion_dim), np.float32)
    for a in range(frames):
        m = float(a) if sync is None else sync.advance(phase[a], bpm[a], int(count[a]))
        f = int(np.floor(m))
        if state.needs_step(f):
            state.step(audio_window(feats, a, runtime.config, "causal"), f)
            if sync is not None:
                sync.update_beats(state)
        out[a] = state.vector_at_time(m)[0]
    return SmplMotion.from_vector(out, FPS).joints()


def _untrained(cfg, tmp: Path) -> Path:
    import torch

    from livedance.model.export import export_onnx, identity_norm
    from livedance.model.fact import FACT

    torch.manual_seed(0)
    return export_onnx(FACT(cfg).eval(), identity_norm(cfg), tmp / "untrained.onnx")[0]


def _row(gen: list[np.ndarray], real: list[np.ndarray], beats: list[np.ndarray]) -> dict:
    r = evaluate(gen, real, FPS, [b * FPS for b in beats])
    return {"BeatAlign_motion_to_music": round(r["BeatAlign"]["motion_to_music"], 4),
            "BeatAlign_music_to_motion": round(r["BeatAlign"]["music_to_motion"], 4),
            **{k: round(r[k], 3) for k in ("FID_k", "FID_g", "Dist_k", "Dist_g")}}


def dancer_report(model: str | Path, motion_dir: Path, music_dir: Path | None,
                  live_stride: int = 4, quick: bool = False) -> dict:
    import tempfile

    from livedance.audio.demo import DemoTrack
    from livedance.features.extractor import track_audio
    from livedance.model.defaults import load_seed
    from livedance.model.runtime import FactRuntime
    from livedance.motion.files import load_motion
    from livedance.train.pairing import warp_to_music

    rt = FactRuntime(model)
    cfg = rt.config
    seconds = 20.0 if quick else 60.0
    clips = {p.stem: load_motion(p, fps=FPS) for p in sorted(motion_dir.glob("*.bvh"))
             if p.stem != "05_01"}
    real = [m.joints() for m in clips.values()]
    held_motion = [clips[k] for k in ("05_15", "05_16") if k in clips]
    # Held-out music: demo tracks (exact beats) and Vibe Ace (tracker beats).
    music = []
    for k, (genre, bpm) in enumerate([("house", 124), ("boom_bap", 92), ("funk", 104),
                                      ("disco", 118)][: 2 if quick else 4]):
        audio, beats = DemoTrack(genre, seed=1000 + 50 + k, bpm=bpm).render(seconds + 2)
        music.append((f"demo-{genre}", audio, beats))
    vibe = music_dir / "Kevin_MacLeod_-_Vibe_Ace.ogg" if music_dir else None
    if vibe is not None and vibe.exists() and not quick:
        from livedance.audio.filesource import read_audio

        audio = read_audio(vibe, SR)
        music.append(("vibe_ace", audio, np.asarray(track_audio(audio).beats)))
    frames = int(seconds * FPS)
    seed = load_seed()[-cfg.motion_frames:]
    fb = [_features(a, with_beats=True) for _, a, _ in music]
    feats = [f[0] for f in fb]
    beats = [b[b < seconds] for _, _, b in music]
    rows: dict[str, dict] = {}
    # Real dance on unrelated music (the paper's "random" row) and warped pairs (ceiling).
    rnd, rnd_beats, warped, warped_beats = [], [], [], []
    for (_, audio, b), k in zip(music, range(len(music)), strict=True):
        m = held_motion[k % len(held_motion)]
        rnd.append(m.joints())
        rnd_beats.append(b[b < m.duration])
        w = warp_to_music(m, b, len(audio) / SR)
        if w is not None:
            rel = b - w.music_start
            warped.append(w.motion.joints())
            warped_beats.append(rel[(rel >= 0) & (rel < w.motion.duration)])
    rows["real dance, unrelated music (random)"] = _row(rnd, real, rnd_beats)
    rows["real dance warped to the music (ceiling)"] = _row(warped, real, warped_beats)
    frozen = SmplMotion.from_vector(np.repeat(seed[-1:], frames, 0), FPS).joints()
    rows["frozen pose"] = _row([frozen] * len(music), real, beats)
    with tempfile.TemporaryDirectory() as td:
        un = FactRuntime(_untrained(cfg, Path(td)))
        rows["untrained model"] = _row([_generate(un, f, seed, frames, live_stride)
                                        for f in feats], real, beats)
    gen1 = [_generate(rt, f, seed, frames, 1) for f in feats]
    rows["ours, stride 1"] = _row(gen1, real, beats)
    genk = [_generate(rt, f, seed, frames, live_stride) for f in feats]
    rows[f"ours, stride {live_stride}, no beat sync"] = _row(genk, real, beats)
    gens = [_generate(rt, f, seed, frames, live_stride) for f in fb]
    rows[f"ours, stride {live_stride} + beat sync (live)"] = _row(gens, real, beats)
    out = {"model": str(model), "seconds": seconds, "held_out_music": [n for n, _, _ in music],
           "table": rows}
    out["long_run"] = long_run(rt, seed, real, live_stride, 60.0 if quick else 600.0)
    out["music_following"] = music_following(rt, seed, live_stride, 20.0 if quick else 40.0,
                                             real)
    return out


def long_run(rt, seed: np.ndarray, real: list[np.ndarray], stride: int,
             seconds: float) -> dict:
    from livedance.audio.demo import DemoTrack

    audio, _ = DemoTrack("house", seed=1090, bpm=122).render(seconds + 1)
    j = _generate(rt, _features(audio, with_beats=True), seed, int(seconds * FPS), stride)
    minute = min(60 * FPS, len(j) // 2)

    def speed(x: np.ndarray) -> float:
        return float(np.linalg.norm(np.diff(x, axis=0), axis=-1).mean() * FPS)

    real_speed = float(np.mean([speed(r) for r in real]))
    parents = np.array(SMPL_PARENTS[1:])
    bones = np.linalg.norm(j[:, 1:] - j[:, parents], axis=-1)
    feet = j[:, [10, 11], 1].min(axis=1)
    root_raw = j[:, 0] - j[0, 0]
    shown = leash_joints(j, fps=FPS)  # what the live engine shows (stage leash, 1 m)
    root = shown[:, 0] - shown[0, 0]
    return {"seconds": seconds, "stride": stride,
            "speed_first_minute": round(speed(j[:minute]), 3),
            "speed_last_minute": round(speed(j[-minute:]), 3),
            "speed_real_dance": round(real_speed, 3),
            "last_over_first": round(speed(j[-minute:]) / max(speed(j[:minute]), 1e-9), 3),
            "last_over_real": round(speed(j[-minute:]) / real_speed, 3),
            "root_max_horizontal_m": round(float(np.linalg.norm(root[:, [0, 2]],
                                                                axis=1).max()), 3),
            "root_max_horizontal_m_raw": round(float(np.linalg.norm(root_raw[:, [0, 2]],
                                                                    axis=1).max()), 3),
            "lowest_foot_m": {"median": round(float(np.median(feet)), 3),
                              "p5": round(float(np.percentile(feet, 5)), 3),
                              "p95": round(float(np.percentile(feet, 95)), 3)},
            "nan": bool(~np.isfinite(j).all()),
            "bone_length_max_std_m": round(float(bones.std(axis=0).max()), 6)}


def music_following(rt, seed: np.ndarray, stride: int, seconds: float,
                    real: list[np.ndarray]) -> dict:
    from livedance.audio.demo import DemoTrack

    frames = int(seconds * FPS)
    a1, b1 = DemoTrack("house", seed=1070, bpm=100).render(seconds + 1)
    a2, b2 = DemoTrack("house", seed=1070, bpm=130).render(seconds + 1)
    a3, _ = DemoTrack("breakbeat", seed=1071, bpm=100).render(seconds + 1)
    # As the live engine plays it: stride and beat sync.
    j1 = _generate(rt, _features(a1, True), seed, frames, stride)
    j2 = _generate(rt, _features(a2, True), seed, frames, stride)
    j3 = _generate(rt, _features(a3, True), seed, frames, stride)
    # The same seed on different music: how far apart the two dances are (Dist_k, Dist_g,
    # normalised by real dance like the table; real clips are about 11 / 5 apart).
    diff = evaluate([j1, j3], real)
    rate1 = len(motion_beats(j1)) / seconds * 60
    rate2 = len(motion_beats(j2)) / seconds * 60
    kb = motion_beats(j1)
    beats = b1[b1 < seconds] * FPS
    half = 0.5 * 60 / 100 * FPS
    return {"different_music_Dist_k": round(diff["Dist_k"], 3),
            "different_music_Dist_g": round(diff["Dist_g"], 3),
            "kinematic_beats_per_min_at_100bpm": round(rate1, 1),
            "kinematic_beats_per_min_at_130bpm": round(rate2, 1),
            "kinematic_rate_ratio_130_over_100": round(rate2 / max(rate1, 1e-9), 3),
            "BeatAlign_own_beats": round(beat_align(kb, beats, FPS), 4),
            "BeatAlign_beats_shifted_half_beat": round(beat_align(kb, beats + half, FPS), 4)}


def format_report(r: dict) -> str:
    cols = ["BeatAlign_motion_to_music", "BeatAlign_music_to_motion", "FID_k", "FID_g",
            "Dist_k", "Dist_g"]
    head = "| | BeatAlign m->M | BeatAlign M->m | FID_k | FID_g | Dist_k | Dist_g |"
    lines = [f"{r['seconds']:.0f}-second generations on held-out music: "
             f"{', '.join(r['held_out_music'])}", "", head, "|---" * 7 + "|"]
    for name, row in r["table"].items():
        lines.append(f"| {name} | " + " | ".join(f"{row[c]}" for c in cols) + " |")
    lines += ["", "long run: " + ", ".join(f"{k} {v}" for k, v in r["long_run"].items()),
              "", "music following: " + ", ".join(f"{k} {v}" for k, v in
                                                r["music_following"].items())]
    return "\n".join(lines)
