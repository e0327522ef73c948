"""`livedance bench dancer`: the quality report of a dancer model, measured as the live
engine plays it (`livedance.engine.offline`: stride, beat sync, crossfades, the
low-energy guard, the stage leash) on held-out music and motion, with baselines measured
the same way.

Held out from the default model's training: motion clips 05_15 and 05_16 (modern) and
salsa trial 14 (60_14, 61_14); demo tracks with seeds >= 1000 and "Vibe Ace". Real dance
for FID: every CMU dance clip at hand (subject 05 and the salsa).

Sections: the paper's table (BeatAlign, FID, Dist) per style; a 10-minute run (speed per
10 s window, freezing, drift, feet, foot skating against real dance's, re-seeds); tempo
following over cuts and a ramp (84-174 BPM); energy (drop vs breakdown speed); the beat
against a half-beat shift; one model step from real windows (does the forecast continue
from the last frame, and does it move?); and a contact sheet PNG of one take.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from livedance.audio.demo import DemoTrack
from livedance.audio.filesource import read_audio
from livedance.bench.showtake import held_out_set, play_show
from livedance.config import Config
from livedance.engine.offline import dance
from livedance.engine.runner import time_steps
from livedance.eval.metrics import (
    beat_align,
    evaluate,
    foot_skating,
    frame_speed,
    motion_beats,
    pop_frames,
    smoothness_vs_real,
)
from livedance.eval.variety import phrase_contrast, reference, variety
from livedance.features.extractor import FeatureExtractor, track_audio
from livedance.model.defaults import load_seed, seed_names
from livedance.model.generate import generate
from livedance.model.runtime import FactRuntime
from livedance.model.window import audio_window
from livedance.motion.files import load_motion
from livedance.motion.motion import SmplMotion
from livedance.motion.skeleton import SMPL_PARENTS
from livedance.progress import say
from livedance.render.offscreen import contact_sheet, save_png
from livedance.render.stage import StageSettings
from livedance.show.timing import show_timing
from livedance.train.pairing import warp_to_music

FPS = 60
SR = 48000
HELD_OUT = ("05_15", "05_16", "60_14", "61_14")
TEMPO_SET = (
    ("house", 84.0, None),
    ("techno", 128.0, None),
    ("breakbeat", 174.0, None),
    ("funk", 100.0, 140.0),
    ("disco", 150.0, None),
    ("boom_bap", 92.0, None),
)
LEVELS = (0.5, 1.0, 2.0)
LONG_RUN_TRACK = ("house", 1090, 122.0)  # the long run's music: held out, with breakdowns


def _speed(j: np.ndarray) -> np.ndarray:
    """Mean joint speed per frame step (m/s)."""
    return np.linalg.norm(np.diff(j, axis=0), axis=-1).mean(axis=-1) * FPS


def _features(audio: np.ndarray) -> np.ndarray:
    """The live extractor's features of a whole piece, one row per motion frame."""
    ex = FeatureExtractor(SR, FPS)
    hop = ex.hop
    return np.array(
        [ex.process(audio[i : i + hop]).copy() for i in range(0, len(audio) - hop + 1, hop)],
        np.float32,
    )


def _body_only(j: np.ndarray) -> np.ndarray:
    """Joint positions (T, 24, 3) with the root's horizontal place taken out: the body's
    own pose (drift across the floor is not dancing)."""
    j = j.copy()
    j[:, :, [0, 2]] -= j[:, :1, [0, 2]]
    return j


def _body(vec: np.ndarray) -> np.ndarray:
    """The body's own pose (`_body_only`) of raw motion vectors."""
    return _body_only(SmplMotion.from_vector(vec, FPS).joints())


def _paper_loop(rt, audio: np.ndarray, seed: np.ndarray, frames: int) -> np.ndarray:
    vec = generate(rt, _features(audio), seed, frames, stride=1)
    return SmplMotion.from_vector(vec, FPS).joints()


@dataclass(frozen=True)
class Play:
    """How the report's offline takes play: the show's config (what `bench dancer
    --config/--set` give), the stride, and the show's step latency (a forecast lands that
    long after it is asked for), or the ask-to-land delays of a real-time take here
    (`land_frames`: each step draws one)."""

    cfg: Config
    stride: int
    step_latency_ms: float = 0.0
    land_frames: tuple[int, ...] = ()


def _live(
    rt,
    audio: np.ndarray,
    seed: np.ndarray,
    seeds: dict,
    frames: int,
    play: Play,
    beat_sync: bool = True,
    style: str = "",
):
    cfg = play.cfg
    if not beat_sync:
        cfg = replace(cfg, engine=replace(cfg.engine, beat_sync=False))
    return dance(
        rt,
        audio,
        seed,
        cfg,
        SR,
        seeds=seeds,
        stride=play.stride,
        frames=frames,
        style=style,
        step_latency_ms=play.step_latency_ms,
        land_frames=play.land_frames or None,
    )


def _untrained(cfg, tmp: Path) -> Path:
    import torch

    from livedance.model.export import export_onnx, identity_norm
    from livedance.model.fact import FACT

    torch.manual_seed(0)
    return export_onnx(FACT(cfg).eval(), identity_norm(cfg), tmp / "untrained.onnx")[0]


SMOOTH_KEYS = ("pops_per_s", "speed_over_real", "accel_over_real", "jerk_over_real")


def _row(
    gen: list[np.ndarray],
    real: list[np.ndarray],
    beats: list[np.ndarray],
    style_real: list[np.ndarray] | None = None,
) -> dict:
    """The paper's metrics against all real dance, and smoothness (pops per second; speed,
    acceleration and jerk over real dance's) against `style_real`, the same style's."""
    r = evaluate(gen, real, FPS, [b * FPS for b in beats])
    sm = smoothness_vs_real(gen, style_real if style_real else real, FPS)
    return {
        "BeatAlign_motion_to_music": round(r["BeatAlign"]["motion_to_music"], 4),
        "BeatAlign_music_to_motion": round(r["BeatAlign"]["music_to_motion"], 4),
        **{k: round(r[k], 3) for k in ("FID_k", "FID_g", "Dist_k", "Dist_g")},
        "speed_m_s": round(float(np.mean([_speed(j).mean() for j in gen])), 3),
        **{k: sm[k] for k in SMOOTH_KEYS},
    }


def _style_of(clip: str) -> str:
    return "salsa" if clip[:2] in ("60", "61") else "modern"


def _real_dance(motion_dirs: list[Path]) -> dict[str, SmplMotion]:
    clips = {}
    for d in motion_dirs:
        for p in sorted(d.glob("*.bvh")):
            if p.stem != "05_01":  # a walk, not dance
                clips[p.stem] = load_motion(p, fps=FPS)
    return clips


def dancer_report(
    model: str | Path,
    motion_dir: Path,
    music_dir: Path | None,
    live_stride: int = 0,
    quick: bool = False,
    salsa_dir: Path | None = None,
    sheet: Path | None = None,
    style: str = "",
    step_latency_ms: float | None = None,
    realtime: bool = False,
    show_cfg: Config | None = None,
    realtime_seconds: float = 0.0,
) -> dict:
    """The report, every take played as `show_cfg` (None: the defaults) configures the
    show; `style` is the one the long run, tempo, energy and music sections
    dance in ("" = the model's first; the paper's table has a row per style). Every
    offline take plays with the show's timing: a forecast lands `step_latency_ms` after
    it is asked for (None: this machine's step, timed now). `realtime` also plays the
    long run through the real-time engine and offline beside it (`realtime_long_run`)."""
    import tempfile

    rt = FactRuntime(model)
    cfg = rt.config
    if style:
        rt.set_style(style)  # (an unknown one is a clear error before any work)
    land: tuple[int, ...] = ()
    if step_latency_ms is None or not live_stride:  # auto: as the show plays here, now
        timing = show_timing(model, show_cfg or Config())
        if not live_stride:
            live_stride = timing.stride or (show_cfg or Config()).model.stride_min
        if step_latency_ms is None:
            land = tuple(int(x) for x in timing.land_frames)
            if land:
                step_latency_ms = timing.latency_ms(FPS)
            else:  # (no step landed in real time: the step timed alone)
                seed = load_seed()[-cfg.motion_frames :]
                step_latency_ms = float(np.median(time_steps(rt, seed)))
    stride = live_stride
    play = Play(show_cfg or Config(), stride, float(step_latency_ms), land)
    seconds = 20.0 if quick else 60.0
    dirs = [motion_dir] + ([salsa_dir] if salsa_dir is not None and salsa_dir.is_dir() else [])
    clips = _real_dance(dirs)
    real = [m.joints() for m in clips.values()]
    by_style = {
        st: [m.joints() for k, m in clips.items() if _style_of(k) == st and k not in HELD_OUT]
        for st in ("modern", "salsa")
    }
    held_motion = [clips[k] for k in HELD_OUT if k in clips]
    music = []
    for k, (genre, bpm) in enumerate(
        [("house", 124), ("boom_bap", 92), ("funk", 104), ("disco", 118)][: 2 if quick else 4]
    ):
        audio, bt = DemoTrack(genre, seed=1000 + 50 + k, bpm=bpm).render(seconds + 2)
        music.append((f"demo-{genre}", audio, bt))
    vibe = music_dir / "Kevin_MacLeod_-_Vibe_Ace.ogg" if music_dir else None
    if vibe is not None and vibe.exists() and not quick:
        audio = read_audio(vibe, SR)
        music.append(("vibe_ace", audio, np.asarray(track_audio(audio).beats)))
    frames = int(seconds * FPS)
    seeds = {n: load_seed(n) for n in seed_names()}
    seed = load_seed()[-cfg.motion_frames :]
    beats: list[np.ndarray] = [b[b < seconds] for _, _, b in music]
    rows: dict[str, dict] = {}
    # Real dance on unrelated music (the paper's "random" row) and warped pairs (ceiling).
    rnd, rnd_beats, warped, warped_beats = [], [], [], []
    for k, (_, audio, b) in enumerate(music):
        m = held_motion[k % len(held_motion)]
        rnd.append(m.joints())
        rnd_beats.append(b[b < m.duration])
        w = warp_to_music(m, b, len(audio) / SR)
        if w is not None:
            rel = b - w.music_start
            warped.append(w.motion.joints())
            warped_beats.append(rel[(rel >= 0) & (rel < w.motion.duration)])
    say(f"bench dancer: stride {stride}, {len(music)} pieces of {seconds:.0f} s; baselines")
    rows["real dance, unrelated music (random)"] = _row(rnd, real, rnd_beats)
    # A ceiling for FID and Dist only: warping real dance onto beats moves its kinematic
    # beats, not every beat-like dip BeatAlign counts; the engine's groove (on for every
    # live row, the untrained model's too) times steps to the beat directly, so a live
    # row, even the untrained one, can score a higher BeatAlign than this one.
    rows["real dance warped to the music (FID/Dist ceiling; not BeatAlign's)"] = _row(
        warped, real, warped_beats
    )
    frozen = SmplMotion.from_vector(np.repeat(seed[-1:], frames, 0), FPS).joints()
    rows["frozen pose"] = _row([frozen] * len(music), real, beats)
    with tempfile.TemporaryDirectory() as td:
        un = FactRuntime(_untrained(cfg, Path(td)))
        rows["untrained model (its BeatAlign is the engine's groove)"] = _row(
            [_live(un, a, seed, seeds, frames, play).positions for _, a, _ in music], real, beats
        )
    styles = rt.styles or [""]
    main_style = style or styles[0]
    say("bench dancer: the paper's loop, then the live engine")
    rows["ours, the paper's loop (stride 1, no beat sync, no leash)"] = _row(
        [_paper_loop(rt, a, seed, frames) for _, a, _ in music], real, beats
    )
    rows[f"ours, stride {stride}, no beat sync"] = _row(
        [
            _live(rt, a, seed, seeds, frames, play, beat_sync=False, style=main_style).positions
            for _, a, _ in music
        ],
        real,
        beats,
    )
    for style in styles:
        rows[f"ours, live{f' ({style})' if style else ''}"] = _row(
            [_live(rt, a, seed, seeds, frames, play, style=style).positions for _, a, _ in music],
            real,
            beats,
            by_style.get(style or "modern") or by_style["modern"],
        )
    out = {
        "model": str(model),
        "seconds": seconds,
        "stride": stride,
        "styles": rt.styles,
        "style": main_style,
        "crossfade_frames": play.cfg.engine.crossfade_frames,
        "step_latency_ms": round(float(step_latency_ms), 1),
        # auto: the ask-to-land delays (audio frames) of a real-time take here, drawn from
        "step_latency_frames_drawn": np.bincount(land).tolist() if land else [],
        "vigour": play.cfg.engine.vigour if rt.vigour is not None else None,
        "held_out_music": [n for n, _, _ in music],
        "real_dance_clips": len(real),
        "table": rows,
    }
    say(f"bench dancer: the {'1' if quick else '10'}-minute run")
    main_real = by_style.get(main_style or "modern") or by_style["modern"]
    out["long_run"] = long_run(
        rt, seed, seeds, real, play, 60.0 if quick else 600.0, main_style, main_real
    )
    if realtime:
        say("bench dancer: the long run and a DJ set through the real-time engine, and offline")
        out["realtime"] = realtime_takes(
            model,
            realtime_seconds or (60.0 if quick else 600.0),
            main_style,
            main_real,
            music_dir,
            play.cfg,
        )
    say("bench dancer: tempo cuts and a ramp")
    out["tempo"] = tempo_following(
        rt, seed, seeds, play, 12.0 if quick else 24.0, main_style, quick
    )
    say("bench dancer: breakdowns and drops")
    out["energy"] = energy_following(rt, seed, seeds, play, main_style, quick, sheet)
    say("bench dancer: one step from real windows")
    out["one_step"] = one_step(
        rt, {k: clips[k] for k in HELD_OUT if k in clips}, music, vigour=play.cfg.engine.vigour
    )
    say("bench dancer: the same seed on different music")
    out["music_following"] = music_following(
        rt, seed, seeds, play, 20.0 if quick else 40.0, real, main_style
    )
    return out


def long_run(
    rt,
    seed: np.ndarray,
    seeds: dict,
    real: list[np.ndarray],
    play: Play,
    seconds: float,
    style: str = "",
    style_real: list[np.ndarray] | None = None,
) -> dict:
    genre, track_seed, bpm = LONG_RUN_TRACK
    track = DemoTrack(genre, seed=track_seed, bpm=bpm)
    audio, _ = track.render(seconds + 1)
    take = _live(rt, audio, seed, seeds, int(seconds * FPS), play, style=style)
    j = take.positions
    sp = _speed(j)
    win = 10 * FPS
    windows = [float(sp[i : i + win].mean()) for i in range(0, len(sp) - win + 1, win)]
    # The track has a drumless 8-bar breakdown every 32 bars, which the dance may take
    # calmly (the energy section): a window mostly in one is counted apart.
    bar_s = 4 * 60.0 / track.bpm
    t_bar = (np.arange(len(sp)) / FPS / bar_s).astype(int)
    in_brk = np.array([track.section(b) == "breakdown" for b in range(t_bar[-1] + 1)])[t_bar]
    brk = [bool(in_brk[i : i + win].mean() > 0.5) for i in range(0, len(sp) - win + 1, win)]
    outside = [w for w, b in zip(windows, brk, strict=True) if not b]
    minute = min(60 * FPS, len(j) // 2)
    real_speed = float(np.mean([_speed(r).mean() for r in real]))
    parents = np.array(SMPL_PARENTS[1:])
    bones = np.linalg.norm(j[:, 1:] - j[:, parents], axis=-1)
    feet = j[:, [10, 11], 1].min(axis=1)
    root = j[:, 0] - j[0, 0]
    pfc_real = float(np.mean([foot_skating(r, FPS) for r in real]))
    pfc = float(
        np.mean([foot_skating(j[i : i + win], FPS) for i in range(0, len(j) - win + 1, win)])
    )
    body = _body_only(j)
    travel = np.linalg.norm(np.diff(j[:, 0, [0, 2]], axis=0), axis=-1) * FPS
    return {
        "seconds": seconds,
        "stride": take.stride,
        "speed_mean": round(float(sp.mean()), 3),
        "body_speed_mean": round(float(_speed(body).mean()), 3),
        "root_travel_speed_mean": round(float(travel.mean()), 3),
        "speed_per_10s": [round(w, 3) for w in windows],
        "speed_min_10s": round(min(windows), 3) if windows else 0.0,
        "windows_below_0.5": int(sum(w < 0.5 for w in windows)),
        "breakdown_windows": [i for i, b in enumerate(brk) if b],
        "speed_min_10s_outside_breakdowns": round(min(outside), 3) if outside else 0.0,
        "windows_below_0.5_outside_breakdowns": int(sum(w < 0.5 for w in outside)),
        "speed_first_minute": round(float(sp[:minute].mean()), 3),
        "speed_last_minute": round(float(sp[-minute:].mean()), 3),
        "speed_real_dance": round(real_speed, 3),
        "last_over_first": round(float(sp[-minute:].mean() / max(sp[:minute].mean(), 1e-9)), 3),
        "mean_over_real": round(float(sp.mean()) / real_speed, 3),
        "revivals": take.revivals,
        "root_max_horizontal_m": round(float(np.linalg.norm(root[:, [0, 2]], axis=1).max()), 3),
        "lowest_foot_m": {
            "median": round(float(np.median(feet)), 3),
            "p5": round(float(np.percentile(feet, 5)), 3),
            "p95": round(float(np.percentile(feet, 95)), 3),
        },
        "foot_skating_PFC": round(pfc, 4),
        "foot_skating_PFC_real": round(pfc_real, 4),
        "PFC_over_real": round(pfc / max(pfc_real, 1e-9), 3),
        "nan": bool(~np.isfinite(j).all()),
        "bone_length_max_std_m": round(float(bones.std(axis=0).max()), 6),
        "smoothness": smoothness_vs_real([j], style_real or real, FPS),
        "variety": variety(j, reference(style_real or real)),
        # how much more the dance changes across the phrase starts the show found than
        # inside its phrases (5-s windows either side; the track has 8-bar phrases)
        "phrases": dict(phrase_contrast(j, take.phrase_frames), sections=take.sections),
        "shaping": take.shaping,
    }


def realtime_takes(
    model: str | Path,
    seconds: float,
    style: str,
    style_real: list[np.ndarray],
    music_dir: Path | None,
    show_cfg: Config | None = None,
) -> dict:
    """The long run's music, and a held-out DJ set (`showtake.held_out_set`), each
    through the show's own engine (`livedance run --input file:...`: the config's
    defaults, the self-tuning stride) in real time, and through the same engine offline
    with forecasts landing after the live run's measured step (p50) at the live run's
    median stride: smoothness and the beat side by side, and how far apart they are."""
    import tempfile

    import soundfile as sf

    genre, seed, bpm = LONG_RUN_TRACK
    audio, beats = DemoTrack(genre, seed=seed, bpm=bpm).render(seconds + 1)
    set_audio, pieces, set_beats = held_out_set(music_dir)
    out = {}
    with tempfile.TemporaryDirectory() as td:
        for name, a, b, secs in (
            ("long_run", audio, beats, seconds),
            ("dj_set", set_audio, set_beats, min(seconds, len(set_audio) / SR - 1)),
        ):
            wav = Path(td) / f"{name}.wav"
            sf.write(wav, a, SR)
            out[name] = _live_vs_offline(model, wav, secs, style, style_real, b, show_cfg)
    out["dj_set"]["pieces"] = pieces
    return out


def _take_figures(take, style_real: list[np.ndarray], beats: np.ndarray) -> dict:
    j = take.positions
    kb = motion_beats(j)
    b = beats[beats < len(j) / FPS] * FPS
    half = 0.5 * float(np.median(np.diff(b))) if len(b) > 2 else 0.0
    own, shifted = beat_align(kb, b, FPS), beat_align(kb, b + half, FPS)
    seg = 12.0
    locked, segs = 0, 0
    kbs = kb / FPS
    for t0 in np.arange(0.0, len(j) / FPS - seg + 1e-6, seg):
        m = beats[(beats >= t0) & (beats < t0 + seg)]
        k = kbs[(kbs >= t0) & (kbs < t0 + seg)]
        mr, kr = _rate(m), _rate(k)
        ratio = kr / mr if mr > 0 else 0.0
        locked += any(abs(ratio / lv - 1.0) <= 0.10 for lv in LEVELS)
        segs += 1
    return {
        **smoothness_vs_real([j], style_real, FPS),
        "variety": variety(j, reference(style_real)),
        "phrases": phrase_contrast(j, take.phrase_frames),
        "BeatAlign": round(own, 4),
        "BeatAlign_half_beat_shifted": round(shifted, 4),
        "tempo_locked_fraction": round(locked / max(segs, 1), 3),
        "stride_min_max": [min(take.stride), max(take.stride)] if take.stride else [],
        "step_ms_p50": round(take.step_ms_p50, 1),
        "held": take.held,
        "dropped": take.dropped,
        "late_frames": take.late_frames,
        "revivals": take.revivals,
    }


def _live_vs_offline(
    model: str | Path,
    wav: Path,
    seconds: float,
    style: str,
    style_real: list[np.ndarray],
    beats: np.ndarray,
    show_cfg: Config | None = None,
) -> dict:
    cfg = copy.deepcopy(show_cfg or Config())
    if style:
        cfg.model.style = style
    live = play_show(cfg, wav, seconds, realtime=True, model=model)
    cfg.model.stride = int(np.median(live.stride)) if live.stride else 0
    # Offline with the live run's own timing: each step at the stride the live run's
    # step of that number had, landing after a delay drawn from the live run's
    # ask-to-land delays (their spread, not only their median).
    off = play_show(
        cfg,
        wav,
        seconds,
        realtime=False,
        model=model,
        step_latency_ms=live.step_ms_p50,
        land_frames=live.land_frames,
        step_strides=live.step_strides,
    )
    res = {
        "live": _take_figures(live, style_real, beats),
        "offline_live_timing": _take_figures(off, style_real, beats),
    }
    a, b = res["live"], res["offline_live_timing"]
    res["offline_over_live"] = {
        k: round(float(b[k]) / float(a[k]), 3) if a[k] else None
        for k in ("pops_per_s", "speed", "accel", "jerk")
    }
    return res


def one_step(
    rt, clips: dict[str, SmplMotion], music: list, windows: int = 12, vigour: float | None = None
) -> dict:
    """One model step from real held-out windows (the music a held-out piece): how far the
    first predicted frame lands from the last input frame against the real next frame's
    step, how much the forecast itself moves against the real continuation, and its pose
    error against simply holding the last frame (cm per joint, the body's own pose). A
    model whose forecasts jump and then hold gets its live motion from the engine's
    crossfades between forecasts, not from the forecasts."""
    cfg = rt.config
    mf, n = cfg.motion_frames, cfg.n_pred
    if rt.vigour is not None:
        rt.set_vigour(Config().engine.vigour if vigour is None else vigour)
    feats = [_features(a) for _, a, _ in music]
    rng = np.random.default_rng(7)
    rows: dict[str, list] = {k: [] for k in ("jump", "step", "fc", "real", "err", "hold")}
    for k, (name, m) in enumerate(clips.items()):
        style = "salsa" if name[:2] in ("60", "61") else "modern"
        if rt.styles:
            rt.set_style(style if style in rt.styles else rt.styles[0])
        vec = m.vector().astype(np.float32)
        f = feats[k % len(feats)]
        hi = min(len(vec), len(f)) - n
        if hi <= mf:
            continue
        for end in rng.integers(mf, hi, windows):
            win, fut = vec[end - mf : end], vec[end : end + n]
            pred = rt.predict(win, audio_window(f, int(end) - 1, cfg))
            jl, jp, jr = _body(win[-1:])[0], _body(pred), _body(fut)
            rows["jump"].append(np.linalg.norm(jp[0] - jl, axis=-1).mean())
            rows["step"].append(np.linalg.norm(jr[0] - jl, axis=-1).mean())
            rows["fc"].append(_speed(jp).mean())
            rows["real"].append(_speed(jr).mean())
            rows["err"].append(np.linalg.norm(jp - jr, axis=-1).mean())
            rows["hold"].append(np.linalg.norm(jl[None] - jr, axis=-1).mean())
    med = {k: float(np.median(v)) if v else float("nan") for k, v in rows.items()}
    return {
        "windows": len(rows["jump"]),
        "first_frame_jump_cm": round(100 * med["jump"], 2),
        "real_frame_step_cm": round(100 * med["step"], 2),
        "forecast_speed_m_s": round(med["fc"], 3),
        "real_continuation_speed_m_s": round(med["real"], 3),
        "pose_error_cm": round(100 * med["err"], 2),
        "hold_last_frame_error_cm": round(100 * med["hold"], 2),
    }


def tempo_set(piece_s: float, quick: bool = False):
    """Demo music with hard tempo cuts and a ramp: (audio, beats in s, [(start, end, name)])."""

    parts = TEMPO_SET[:3] if quick else TEMPO_SET
    audio, beats, spans, t = [], [], [], 0.0
    for k, (genre, bpm, end) in enumerate(parts):
        tr = DemoTrack(
            genre, seed=1200 + k, bpm=bpm, bpm_end=end, ramp_bars=12, breakdowns=False, intro=False
        )
        dur = piece_s * (1.5 if end else 1.0)
        a, b = tr.render(dur)
        a = a[: int(dur * SR)]
        audio.append(a)
        beats.append(b[b < dur] + t)
        spans.append((t, t + dur, f"{genre} {bpm:.0f}" + (f"->{end:.0f}" if end else "") + " BPM"))
        t += dur
    return np.concatenate(audio), np.concatenate(beats), spans


def _rate(times: np.ndarray) -> float:
    """Events per minute from their median interval (robust to a missed or extra one)."""
    return 60.0 / float(np.median(np.diff(times))) if len(times) >= 3 else 0.0


def tempo_following(
    rt,
    seed: np.ndarray,
    seeds: dict,
    play: Play,
    piece_s: float,
    style: str = "",
    quick: bool = False,
) -> dict:
    """Over cuts and a ramp: in each 12-s segment, is the dance's kinematic beat rate at
    1/2, 1 or 2 times the music's (within 10 %)?"""
    audio, beats, spans = tempo_set(piece_s, quick)
    take = _live(rt, audio, seed, seeds, len(audio) // (SR // FPS), play, style=style)
    kb = motion_beats(take.positions) / FPS
    segs, locked = [], 0
    seg = 12.0
    for t0 in np.arange(0.0, len(audio) / SR - seg + 1e-6, seg):
        m = beats[(beats >= t0) & (beats < t0 + seg)]
        k = kb[(kb >= t0) & (kb < t0 + seg)]
        mr, kr = _rate(m), _rate(k)
        ratio = kr / mr if mr > 0 else 0.0
        ok = any(abs(ratio / lv - 1.0) <= 0.10 for lv in LEVELS)
        locked += ok
        segs.append(
            {
                "start_s": round(float(t0), 1),
                "music_bpm": round(mr, 1),
                "kinematic_per_min": round(kr, 1),
                "ratio": round(ratio, 3),
                "locked": bool(ok),
                "beat_align": round(beat_align(k * FPS, m * FPS, FPS), 3),
            }
        )
    return {
        "pieces": [s[2] for s in spans],
        "segments": segs,
        "locked_fraction": round(locked / max(len(segs), 1), 3),
    }


def energy_following(
    rt,
    seed: np.ndarray,
    seeds: dict,
    play: Play,
    style: str = "",
    quick: bool = False,
    sheet: Path | None = None,
) -> dict:
    """Demo tracks with an 8-bar drumless breakdown and the drop after it: the dance's
    speed in the drop over its speed in the breakdown (the first bar of each, a
    transition, left out)."""

    out = []
    tracks = [("house", 120.0), ("techno", 128.0)][: 1 if quick else 2]
    takes = []
    for k, (genre, bpm) in enumerate(tracks):
        tr = DemoTrack(genre, seed=1300 + k, bpm=bpm)
        bar = 4 * 60.0 / bpm
        audio, _ = tr.render(42 * bar)
        take = _live(rt, audio, seed, seeds, int(41 * bar * FPS), play, style=style)
        sp = _speed(take.positions)
        t = np.arange(len(sp)) / FPS
        brk = sp[(t >= 25 * bar) & (t < 32 * bar)]  # bars 24-31 are the breakdown
        drop = sp[(t >= 33 * bar) & (t < 40 * bar)]
        main = sp[(t >= 9 * bar) & (t < 24 * bar)]
        out.append(
            {
                "track": f"demo-{genre} {bpm:.0f} BPM",
                "speed_main": round(float(main.mean()), 3),
                "speed_breakdown": round(float(brk.mean()), 3),
                "speed_drop": round(float(drop.mean()), 3),
                "drop_over_breakdown": round(float(drop.mean() / max(brk.mean(), 1e-9)), 3),
            }
        )
        takes.append((take, bar))
    res = {
        "tracks": out,
        "drop_over_breakdown": round(float(np.mean([o["drop_over_breakdown"] for o in out])), 3),
    }
    if sheet is not None:
        res["contact_sheet"] = str(write_sheet(takes[0][0].positions, takes[0][1], sheet))
    return res


def sheet_frames(joints: np.ndarray, bar: float) -> tuple[list[int], list[str]]:
    """The contact sheet's eight moments: four of the main part, two of the breakdown,
    two of the drop, labelled; where the take pops, the worst pop (the frame after the
    jump) takes the last panel, marked."""
    times = [10, 14, 18, 22, 27, 30, 34, 38]
    sections = ["main"] * 4 + ["breakdown"] * 2 + ["drop"] * 2
    frames = [min(int(b * bar * FPS), len(joints) - 1) for b in times]
    labels = [
        f"{f / FPS:5.1f} s  bar {b}  {s}" for f, b, s in zip(frames, times, sections, strict=True)
    ]
    pops = pop_frames(joints, FPS)
    if len(pops):
        sp = frame_speed(joints, FPS)
        worst = int(pops[np.argmax(sp[pops])])
        frames[-1] = worst + 1
        labels[-1] = f"POP {(worst + 1) / FPS:5.1f} s  {sp[worst]:.1f} m/s  ({len(pops)} pops)"
    return frames, labels


def write_sheet(joints: np.ndarray, bar: float, path: Path) -> Path:
    """The take's contact sheet (`sheet_frames`) as a PNG."""
    frames, labels = sheet_frames(joints, bar)
    img = contact_sheet(
        joints, FPS, frames, StageSettings(camera="front", hud=False), labels=labels
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_png(img, path)
    return path


def music_following(
    rt,
    seed: np.ndarray,
    seeds: dict,
    play: Play,
    seconds: float,
    real: list[np.ndarray],
    style: str = "",
) -> dict:
    frames = int(seconds * FPS)
    a1, b1 = DemoTrack("house", seed=1070, bpm=100).render(seconds + 1)
    a3, _ = DemoTrack("breakbeat", seed=1071, bpm=100).render(seconds + 1)
    j1 = _live(rt, a1, seed, seeds, frames, play, style=style).positions
    j3 = _live(rt, a3, seed, seeds, frames, play, style=style).positions
    # The same seed on different music: how far apart the two dances are (Dist_k, Dist_g,
    # normalised by real dance like the table; real clips are about 11 / 5 apart).
    diff = evaluate([j1, j3], real)
    kb = motion_beats(j1)
    beats = b1[b1 < seconds] * FPS
    half = 0.5 * 60 / 100 * FPS
    own = beat_align(kb, beats, FPS)
    shifted = beat_align(kb, beats + half, FPS)
    return {
        "different_music_Dist_k": round(diff["Dist_k"], 3),
        "different_music_Dist_g": round(diff["Dist_g"], 3),
        "BeatAlign_own_beats": round(own, 4),
        "BeatAlign_beats_shifted_half_beat": round(shifted, 4),
        "own_minus_shifted": round(own - shifted, 4),
    }


def format_report(r: dict) -> str:
    cols = [
        "BeatAlign_motion_to_music",
        "BeatAlign_music_to_motion",
        "FID_k",
        "FID_g",
        "Dist_k",
        "Dist_g",
        "speed_m_s",
        *SMOOTH_KEYS,
    ]
    head = (
        "| | BeatAlign m->M | BeatAlign M->m | FID_k | FID_g | Dist_k | Dist_g | speed "
        "| pops/s | speed/real | accel/real | jerk/real |"
    )
    lines = [
        f"{r['seconds']:.0f}-second takes as played live (stride {r['stride']}, forecasts "
        f"landing {r.get('step_latency_ms', 0)} ms after they are asked for) on "
        f"held-out music: {', '.join(r['held_out_music'])}",
        "",
        head,
        "|---" * (len(cols) + 1) + "|",
    ]
    for name, row in r["table"].items():
        lines.append(f"| {name} | " + " | ".join(f"{row[c]}" for c in cols) + " |")
    lr = r["long_run"]
    lines += [
        "",
        "long run: "
        + ", ".join(f"{k} {v}" for k, v in lr.items() if k not in ("speed_per_10s", "smoothness")),
        "long run smoothness: " + ", ".join(f"{k} {v}" for k, v in lr["smoothness"].items()),
        "speed per 10 s: " + " ".join(f"{v:.2f}" for v in lr["speed_per_10s"]),
        "",
        f"tempo following: locked in {r['tempo']['locked_fraction']:.0%} of 12-s "
        f"segments over {', '.join(r['tempo']['pieces'])}",
    ]
    for s in r["tempo"]["segments"]:
        lines.append(
            f"  {s['start_s']:6.1f} s: music {s['music_bpm']} BPM, dance "
            f"{s['kinematic_per_min']}/min (x{s['ratio']}) "
            f"{'locked' if s['locked'] else 'NOT locked'}"
        )
    lines += ["", f"energy: drop / breakdown speed {r['energy']['drop_over_breakdown']}"]
    lines += [
        f"  {t['track']}: main {t['speed_main']}, breakdown {t['speed_breakdown']}, drop "
        f"{t['speed_drop']} m/s"
        for t in r["energy"]["tracks"]
    ]
    if "contact_sheet" in r["energy"]:
        lines.append(f"  contact sheet: {r['energy']['contact_sheet']}")
    lines += [
        "",
        "music following: " + ", ".join(f"{k} {v}" for k, v in r["music_following"].items()),
    ]
    for take, res in r.get("realtime", {}).items():
        lines.append("")
        for name in ("live", "offline_live_timing"):
            lines.append(f"{take}, {name}: " + ", ".join(f"{k} {v}" for k, v in res[name].items()))
        over = res["offline_over_live"]
        lines.append(f"{take}, offline / live: " + ", ".join(f"{k} {v}" for k, v in over.items()))
    if "one_step" in r:
        lines.append("one step: " + ", ".join(f"{k} {v}" for k, v in r["one_step"].items()))
    return "\n".join(lines)
