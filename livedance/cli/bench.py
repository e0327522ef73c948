"""`livedance bench TARGET`: benchmarks that print figures (one JSON object with --json),
one subcommand per target, each with only its own flags."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from livedance.bench import crew as crew_bench
from livedance.bench import engine as engine_bench
from livedance.bench import features as features_bench
from livedance.bench import model as model_bench
from livedance.bench.dancer import dancer_report, format_report
from livedance.cli.common import (
    add_config_args,
    default_data_dir,
    load_cli_config,
    number,
    parse_step_latency,
    step_latency_flag,
)
from livedance.errors import EXIT_OK, InputError
from livedance.model.defaults import default_model_path
from livedance.render import bench as render_bench


def _print(args: argparse.Namespace, res: dict, fmt) -> int:
    print(json.dumps(res) if args.json else fmt(res))
    return EXIT_OK


def bench_features(args: argparse.Namespace) -> int:
    data = default_data_dir()
    music = Path(args.music) if args.music else (data / "music" if data else None)
    refs = (
        Path(args.references)
        if args.references
        else (Path(__file__).resolve().parents[2] / "tests" / "data" / "beats")
    )
    if args.references and not refs.is_dir():
        raise InputError(f"--references {refs}: no such folder")
    return _print(
        args,
        features_bench.run_bench(music, quick=args.quick, refs_dir=refs if refs.is_dir() else None),
        features_bench.format_bench,
    )


def bench_model(args: argparse.Namespace) -> int:
    return _print(
        args, model_bench.run_bench(args.preset or None, quick=args.quick), model_bench.format_bench
    )


def bench_engine(args: argparse.Namespace) -> int:
    cfg = load_cli_config(args, [] if args.stride is None else [f"model.stride={args.stride}"])
    model = args.model or cfg.model.path or default_model_path()
    res = engine_bench.run_bench(Path(model), args.seconds, cfg, window=args.window)
    return _print(args, res, engine_bench.format_bench)


def bench_render(args: argparse.Namespace) -> int:
    return _print(
        args, render_bench.run_bench(frames=60 if args.quick else 240), render_bench.format_bench
    )


def bench_dancer(args: argparse.Namespace) -> int:
    data = default_data_dir()
    motion = (
        Path(args.motion) if args.motion else (data / "motion" / "cmu_subject05" if data else None)
    )
    if motion is None or not motion.is_dir():
        raise InputError("give --motion DIR (the CMU subject 05 BVH folder)")
    music = Path(args.music) if args.music else (data / "music" if data else None)
    salsa = (
        Path(args.salsa)
        if args.salsa
        else (motion.parent / "cmu_salsa" if (motion.parent / "cmu_salsa").is_dir() else None)
    )
    cfg = load_cli_config(args)
    res = dancer_report(
        args.model or cfg.model.path or default_model_path(),
        motion,
        music,
        live_stride=args.stride or cfg.model.stride,
        quick=args.quick,
        salsa_dir=salsa,
        sheet=Path(args.sheet) if args.sheet else None,
        style=args.style or "",
        step_latency_ms=parse_step_latency(args.step_latency),
        realtime=args.realtime,
        show_cfg=cfg,
        realtime_seconds=args.realtime_seconds,
    )
    return _print(args, res, format_report)


def bench_crew(args: argparse.Namespace) -> int:
    data = default_data_dir()
    motion = (
        Path(args.motion) if args.motion else (data / "motion" / "cmu_subject05" if data else None)
    )
    if motion is None or not motion.is_dir():
        raise InputError("give --motion DIR (the CMU subject 05 BVH folder)")
    cfg = load_cli_config(args)
    if cfg.crew.dancers < 2:
        cfg.crew.dancers = 4
    try:
        res = crew_bench.crew_report(
            args.model or cfg.model.path or default_model_path(),
            motion,
            cfg,
            seconds=args.seconds,
            step_latency_ms=parse_step_latency(args.step_latency),
        )
    except ValueError as exc:
        raise InputError(str(exc)) from None
    return _print(args, res, crew_bench.format_crew)


def _common(p: argparse.ArgumentParser, quick: bool = True) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object")
    if quick:
        p.add_argument("--quick", action="store_true", help="fewer, shorter clips")


def _music(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--music",
        metavar="DIR",
        help="folder with the real music (default: "
        "../shared/data/music beside the checkout, else its tests/data/shared)",
    )


def register(sub) -> None:  # argparse's subparsers action
    p = sub.add_parser(
        "bench",
        help="benchmarks that print figures",
        description="Benchmarks that print figures; `livedance bench TARGET --help` for each.",
    )
    targets = p.add_subparsers(dest="target", metavar="TARGET", required=True)

    t = targets.add_parser(
        "features",
        help="per-frame extraction cost and beat-tracker "
        "accuracy (synthetic and real music) against plain aubio, "
        "librosa and madmom's online tracker",
    )
    _common(t)
    _music(t)
    t.add_argument(
        "--references",
        metavar="DIR",
        help="reference beats of the real songs (default: the checkout's tests/data/beats)",
    )
    t.set_defaults(func=bench_features)

    t = targets.add_parser(
        "model",
        help="FACT step latency per preset (onnxruntime "
        "fp32/int8, torch eager), sustainable fps per stride, weight sizes",
    )
    _common(t)
    t.add_argument(
        "--preset",
        action="append",
        metavar="NAME",
        help="model presets to time (repeatable; default live and paper)",
    )
    t.set_defaults(func=bench_model)

    t = targets.add_parser(
        "engine",
        help="offline fps and a real-time run through the JACK "
        "input: tick timing, drops, held frames, stride, model steps, CPU, "
        "memory, audio-in to OSC-out latency of clicks",
    )
    _common(t, quick=False)
    t.add_argument(
        "--seconds",
        type=number(above=0, hi=86400),
        default=30.0,
        help="length of the real-time run (default 30)",
    )
    t.add_argument("--model", metavar="MODEL.onnx", help="default: the shipped model")
    t.add_argument(
        "--stride",
        type=number(int, 1, 240),
        default=None,
        help="the live stride (default [model] stride: self-tuning)",
    )
    t.add_argument(
        "--window",
        action="store_true",
        help="run with the projection window open ([render] width x height), as a show "
        "with a window does",
    )
    add_config_args(t)
    t.set_defaults(func=bench_engine)

    t = targets.add_parser(
        "render",
        help="offscreen frames per second of the stage at 720p "
        "and 1080p, and the render scale for 60 FPS",
    )
    _common(t)
    t.set_defaults(func=bench_render)

    t = targets.add_parser(
        "dancer",
        help="the quality report of a dancer model as played "
        "live on held-out music and motion, with baselines, long-run "
        "behaviour, tempo and energy following, foot skating",
    )
    _common(t)
    t.add_argument("--model", metavar="MODEL.onnx", help="default: the shipped one")
    t.add_argument("--motion", metavar="DIR", help="CMU subject 05 BVH folder")
    t.add_argument(
        "--salsa", metavar="DIR", help="CMU salsa BVH folder (default: cmu_salsa beside --motion)"
    )
    t.add_argument("--sheet", metavar="PNG", help="write a contact sheet of one take")
    t.add_argument(
        "--stride",
        type=number(int, 1, 240),
        default=None,
        help="the stride the takes are played at (default: the one the live "
        "engine's warm-up picks on this machine, as a show would start)",
    )
    t.add_argument(
        "--style",
        metavar="NAME",
        help="the style the long run, tempo, energy and music sections dance in "
        "(default: the model's first)",
    )
    step_latency_flag(t)
    t.add_argument(
        "--realtime",
        action="store_true",
        help="also play the long run through the real-time engine (a file source at real "
        "speed) and offline with its measured timing, and compare their smoothness",
    )
    t.add_argument(
        "--realtime-seconds",
        type=number(lo=0, hi=86400),
        default=0.0,
        metavar="S",
        help="how long each real-time take lasts (default: 60 with --quick, else 600)",
    )
    _music(t)
    add_config_args(t)
    t.set_defaults(func=bench_dancer)

    t = targets.add_parser(
        "crew",
        help="a crew as the show plays it: the batched step beside one dancer's, each "
        "dancer's smoothness, how different they dance, pelvis gaps through formation "
        "changes, unison and canon (default --set crew.dancers=4)",
    )
    _common(t, quick=False)
    t.add_argument("--model", metavar="MODEL.onnx", help="default: the shipped one")
    t.add_argument("--motion", metavar="DIR", help="CMU subject 05 BVH folder")
    t.add_argument(
        "--seconds", type=number(above=0, hi=86400), default=20.0, help="length of each take (s)"
    )
    step_latency_flag(t)
    add_config_args(t)
    t.set_defaults(func=bench_crew)
