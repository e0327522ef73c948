"""`livedance` commands for the show: run and demo (live), replay (a take), render (offline,
as played live), snapshot, config."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from livedance.audio.filesource import read_audio
from livedance.cli.common import (
    add_config_args,
    add_look_args,
    check_duration,
    load_cli_config,
    number,
    parse_step_latency,
    step_latency_flag,
)
from livedance.config import to_toml
from livedance.engine.offline import latency_frames, play
from livedance.engine.runner import live_stride, time_steps
from livedance.errors import (
    EXIT_OK,
    InputError,
    LivedanceError,
    UsageError,
)
from livedance.features.extractor import extract_features, track_audio
from livedance.model.defaults import DEFAULT_SEED, default_model_path, fit_seed, load_seed
from livedance.model.generate import generate, neutral_seed
from livedance.model.runtime import FactRuntime
from livedance.motion.files import load_motion, save_motion
from livedance.motion.motion import SmplMotion
from livedance.motion.rotations import matrix_to_quaternion
from livedance.progress import say
from livedance.render.offscreen import parse_size, render_motion_frames, save_png, write_video
from livedance.render.stage import StageSettings
from livedance.render.themes import theme
from livedance.show.harness import close_engine, open_engine, run_replay, run_show
from livedance.show.timing import SHOW_TIMING_S, show_timing


def cmd_run(args: argparse.Namespace) -> int:
    check_duration(args.duration)
    flags = []
    if args.stride:
        flags.append(f"model.stride={args.stride}")
    if args.fullscreen:
        flags.append("render.fullscreen=true")
    if args.monitor is not None:
        flags.append(f"render.monitor={json.dumps(args.monitor)}")
    if args.dev_shaders:
        flags.append(f"render.shader_dir={json.dumps(args.dev_shaders)}")
    if args.record:
        flags.append(f"record.dir={json.dumps(args.record)}")
    cfg = load_cli_config(args, flags)
    spec = args.input or (
        "demo"
        if cfg.audio.source == "demo"
        else f"file:{cfg.audio.file}"
        if cfg.audio.source == "file"
        else cfg.audio.device
    )
    targets = args.osc or cfg.osc.targets
    window = False if (args.no_window or args.headless) else None
    res = run_show(cfg, spec, args.model, targets, args.duration, quiet=args.quiet, window=window)
    if res.get("input_ended"):
        print(f"livedance {args.command}: the input ended: {res['input_ended']}", file=sys.stderr)
    print(
        f"stopped after {res['ticks']} ticks; dropped {res['dropped_ticks']}, held "
        f"{res['held']}, {res['model_steps']} model steps"
        + (f", {res['window_frames']} window frames" if res["window_frames"] else "")
        + (
            " (at the end: render scale {scale:g}, cap {cap_fps:g} FPS, {frame_ms:g} ms a "
            "frame)".format(**res["window_budget"])
            if res.get("window_budget")
            else ""
        )
    )
    for take in res["takes"]:
        print(f"recorded {take}")
    if res["record_error"]:
        print(f"livedance {args.command}: {res['record_error']}", file=sys.stderr)
    return EXIT_OK


def cmd_replay(args: argparse.Namespace) -> int:
    cfg = load_cli_config(args)
    window = False if args.no_window else None
    res = run_replay(
        cfg,
        args.session,
        args.osc or cfg.osc.targets,
        loop=args.loop,
        t_from=args.t_from,
        t_to=args.t_to,
        window=window,
        quiet=args.quiet,
    )
    print(
        f"replayed {res['frames']} of {res['poses']} frames from {res['take']} "
        f"({res['duration_s']:.1f} s recorded)"
    )
    return EXIT_OK


def cmd_render(args: argparse.Namespace) -> int:
    if not args.out and not args.video:
        raise LivedanceError("give --out MOTION and/or --video OUT")
    check_duration(args.duration)
    if args.video and str(args.video).lower().endswith(".mp4"):
        import shutil

        if shutil.which("ffmpeg") is None:  # say so now, not after the dance is generated
            raise InputError(
                f"--video {args.video}: writing MP4 needs ffmpeg, which is not "
                "installed (Debian: apt install ffmpeg); or give a folder for "
                "PNG frames"
            )
    conf = load_cli_config(args)
    model = args.model or conf.model.path or default_model_path()
    cfg = FactRuntime(model).config
    if args.seed_motion:
        seed = load_motion(args.seed_motion, fps=cfg.fps).vector().astype("float32")
    elif args.seed == "standing":
        seed = neutral_seed(cfg.motion_frames)
    else:
        seed = load_seed(args.seed)
    what = args.seed_motion or f"seed {args.seed or DEFAULT_SEED}"
    seed, held = fit_seed(seed, cfg.motion_frames, what)
    if held and args.paper_loop:  # (the live engine's path says so itself)
        say(
            f"render: the seed is shorter than the model's {cfg.motion_frames}-frame motion "
            "window: it starts with its first pose held"
        )
    if args.paper_loop:
        say(f"render: the paper's loop on {args.music}")
        motion, how = _render_paper_loop(args, model, seed, conf.audio.sample_rate)
    else:  # the live engine's own path, offline: what the show plays
        if args.stride:
            conf.model.stride = args.stride
        ms = parse_step_latency(args.step_latency)
        timing = None
        if ms is None:  # auto: as the show plays here, now (its strides and step delays)
            say(f"render: timing the show here ({SHOW_TIMING_S:.0f} s in real time)")
            timing = show_timing(model, conf)
        eng, osc = open_engine(conf, f"file:{args.music}", model, [], realtime=False, seed=seed)
        try:
            if timing is not None and timing.land_frames:
                eng.step_latency_draws = np.asarray(timing.land_frames, np.int64)
                ms = timing.latency_ms(cfg.fps)
            else:  # (a latency given, or no step landed in real time: the step timed alone)
                if ms is None:
                    ms = float(np.median(time_steps(eng.runtime, eng.motion.history)))
                eng.step_latency_frames = latency_frames(ms, cfg.fps)
            if not conf.model.stride:  # self-tuning: the stride the show settled at here
                lo = conf.model.stride_min
                got = timing.stride if timing is not None else 0
                eng.controls.stride = got or live_stride(eng.runtime, eng.motion.history, lo)
            say(f"render: dancing to {args.music} as the live engine would")
            take = play(eng, None if args.duration is None else int(args.duration * cfg.fps))
            if not len(take.positions):
                raise InputError(f"{args.music}: holds no audio to dance to")
        finally:
            close_engine(eng, osc)
        motion = take.motion()
        how = (
            f"as played live: stride {take.stride}, forecasts landing {ms:.0f} ms after "
            f"they are asked for{' (median of the show timed here)' if timing else ''}, beat sync "
            f"{'on' if conf.engine.beat_sync else 'off'}, stage leash "
            f"{conf.engine.stage_radius_m:g} m, {take.revivals} re-seeds"
        )
    if args.out:
        save_motion(motion, args.out)
        print(
            f"{args.music} -> {args.out}: {len(motion)} frames ({motion.duration:.1f} s) "
            f"at {cfg.fps} fps, {how}"
        )
    if args.video:
        sr = conf.audio.sample_rate
        beats = track_audio(read_audio(args.music, sr), sr, cfg.fps).beats
        say(f"render: drawing {len(motion)} frames to {args.video}")
        print(
            write_video(
                motion.joints().astype("float32"),
                cfg.fps,
                args.video,
                parse_size(args.size),
                _render_settings(args),
                music=args.music,
                beats=np.asarray(beats),
                quats=matrix_to_quaternion(motion.rotations).astype("float32"),
            )
        )
    return EXIT_OK


def _render_paper_loop(args: argparse.Namespace, model: str | Path, seed, sample_rate: int):
    """The paper's autoregressive loop (research): stride 1 unless --stride, no beat sync,
    no leash, the chosen alignment."""

    rt = FactRuntime(model)
    cfg = rt.config
    feats = extract_features(args.music, sample_rate, cfg.fps)
    if len(feats) < cfg.audio_frames:
        raise InputError(
            f"{args.music}: {len(feats) / cfg.fps:.1f} s of music is shorter "
            f"than one model window ({cfg.audio_frames / cfg.fps:.1f} s)"
        )
    frames = len(feats) if args.duration is None else min(len(feats), int(args.duration * cfg.fps))
    stride = args.stride or 1
    vec = generate(rt, feats, seed, frames, stride=stride, alignment=args.alignment)
    return SmplMotion.from_vector(vec, fps=cfg.fps), (
        f"paper loop: stride {stride}, alignment {args.alignment or cfg.alignment}"
    )


def _render_settings(args: argparse.Namespace):
    r = load_cli_config(args).render
    try:
        settings = StageSettings.from_config(
            r,
            theme=args.theme or r.theme,
            camera=args.camera or r.camera,
            hud=False,
            avatar=getattr(args, "avatar", None) or r.avatar,
        )
        theme(settings.theme)
    except ValueError as exc:
        raise UsageError(f"--theme: {exc}") from None
    return settings


def cmd_snapshot(args: argparse.Namespace) -> int:
    size = parse_size(args.size)
    settings = _render_settings(args)
    motion = load_motion(args.motion)
    joints = motion.joints().astype("float32")
    quats = matrix_to_quaternion(motion.rotations).astype("float32")
    n = len(joints)
    if not -n <= args.frame < n:
        raise InputError(
            f"{args.motion}: --frame {args.frame} is out of range (the motion "
            f"has {n} frames, 0..{n - 1})"
        )
    f = args.frame % n
    # Settle the camera on this pose, as the live camera would after a moment.
    for _, img in render_motion_frames(
        joints[f : f + 1], 60.0, size, settings, quats=quats[f : f + 1]
    ):
        save_png(img, args.out)
    print(f"{args.motion} frame {f} -> {args.out} ({size[0]}x{size[1]}, camera {settings.camera})")
    return EXIT_OK


def cmd_config(args: argparse.Namespace) -> int:
    print(to_toml(load_cli_config(args)), end="")
    return EXIT_OK


def register(sub) -> None:  # argparse's subparsers action
    for name, helptext in (
        ("run", "run the live engine: audio in, poses out over OSC"),
        (
            "demo",
            "the main job on embedded defaults: demo music, the "
            "shipped model, OSC to 127.0.0.1:9000",
        ),
    ):
        p = sub.add_parser(
            name, help=helptext, description=helptext + ". Ctrl-C or SIGTERM stops cleanly."
        )
        p.add_argument(
            "--input",
            metavar="NAME|file:PATH|demo[:GENRE]",
            default="demo" if name == "demo" else None,
            help="audio device name/index, a file, or the demo generator",
        )
        p.add_argument("--model", metavar="MODEL.onnx", help="default: the shipped model")
        p.add_argument(
            "--osc",
            action="append",
            metavar="HOST:PORT[/PROFILE]",
            help="OSC target (repeatable; profiles core, td, packed, vmc)",
        )
        p.add_argument(
            "--stride", type=number(int, 1, 240), help="predicted frames kept per model step"
        )
        p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
        p.add_argument(
            "--no-window",
            action="store_true",
            help="no projection window (it opens by default where a display exists)",
        )
        p.add_argument("--headless", action="store_true", help="the same as --no-window")
        p.add_argument(
            "--fullscreen",
            action="store_true",
            help="fullscreen on the chosen monitor ([render] monitor)",
        )
        p.add_argument("--monitor", metavar="INDEX|NAME", help="monitor for the window")
        p.add_argument(
            "--dev-shaders",
            metavar="DIR",
            help="load shaders from DIR and hot-reload them when they change",
        )
        p.add_argument(
            "--record",
            metavar="DIR",
            help="rehearsal recording: takes go to "
            "DIR/take-NNN (audio, features, poses, events, controls, config, "
            "model); replay with `livedance replay`",
        )
        p.add_argument("-q", "--quiet", action="store_true", help="no status line")
        add_config_args(p)
        p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "replay",
        help="replay a recorded take over OSC and to the window",
        description="Sends the recorded pose stream and events at their "
        "recorded timing, byte for byte the OSC of the live run. "
        "A damaged take replays up to the damage.",
    )
    p.add_argument(
        "session", metavar="DIR", help="a take folder, or a --record folder (its newest take)"
    )
    p.add_argument(
        "--osc",
        action="append",
        metavar="HOST:PORT[/PROFILE]",
        help="OSC target (repeatable); default [osc] targets",
    )
    p.add_argument("--loop", action="store_true", help="start again at the end")
    p.add_argument(
        "--from",
        dest="t_from",
        type=number(lo=0),
        metavar="S",
        help="start S seconds into the take",
    )
    p.add_argument("--to", dest="t_to", type=number(above=0), metavar="S", help="stop at S seconds")
    p.add_argument("--no-window", action="store_true", help="OSC only")
    p.add_argument("-q", "--quiet", action="store_true")
    add_config_args(p)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser(
        "render",
        help="generate dance for a music file offline",
        description="Runs the live engine over the music as fast as possible "
        "(stride, beat sync, crossfades, stage leash: what the "
        "show plays). --paper-loop runs the paper's autoregressive "
        "loop instead (keep the first predicted frame of each step; "
        "--stride K keeps K).",
    )
    p.add_argument("music", metavar="MUSIC_FILE")
    p.add_argument("--out", metavar="OUT.npz|OUT.bvh", help="write the motion")
    p.add_argument(
        "--video",
        metavar="OUT.mp4|DIR",
        help="render the dance: MP4 with the music (needs ffmpeg) or a folder of PNG frames",
    )
    add_look_args(p)
    add_config_args(p)
    p.add_argument("--model", metavar="MODEL.onnx", help="default: the shipped model")
    p.add_argument(
        "--seed",
        metavar="NAME",
        help="named seed motion shipped with livedance "
        "(see `livedance info --seeds`), or 'standing'; default cmu05_02",
    )
    p.add_argument(
        "--seed-motion",
        metavar="FILE",
        help="motion file whose last frames seed the generation (overrides --seed)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="seconds (default: the music)")
    p.add_argument(
        "--paper-loop",
        action="store_true",
        help="the paper's stride-1 loop without beat sync or leash (research)",
    )
    p.add_argument(
        "--alignment",
        choices=("paper", "causal"),
        help="music window alignment of --paper-loop (default: the model's)",
    )
    p.add_argument(
        "--stride",
        type=number(int, 1, 240),
        default=0,
        help="predicted frames kept per step (default: as live; 1 with --paper-loop)",
    )
    step_latency_flag(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser(
        "snapshot",
        help="render one frame of a motion to a PNG (offscreen)",
        description="Offscreen through EGL: no display needed.",
    )
    p.add_argument("motion", metavar="MOTION", help="npz, BVH or AIST++ pkl")
    p.add_argument(
        "--frame", type=number(int), default=0, help="frame index (negative: from the end)"
    )
    p.add_argument("--out", required=True, metavar="OUT.png")
    add_look_args(p)
    add_config_args(p)
    p.set_defaults(func=cmd_snapshot)

    p = sub.add_parser("config", help="print the effective configuration as TOML")
    add_config_args(p)
    p.set_defaults(func=cmd_config)
