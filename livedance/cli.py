"""The `livedance` command line: parses arguments and calls into the package.

Exit codes: 0 ok, 1 failure while running, 2 bad command line, 3 bad input file or data,
4 bad config.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from livedance import __version__
from livedance.errors import EXIT_FAILURE, EXIT_OK, LivedanceError


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE",
                   help="TOML config file (the built-in defaults are configs/default.toml)")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[],
                   dest="overrides", help="override one config value (repeatable)")


def load_cli_config(args: argparse.Namespace, flag_overrides: Sequence[str] = ()):
    """Config from --config, then --set, then the subcommand's own flags (last wins)."""
    from livedance.config import apply_overrides, load_config

    cfg = load_config(args.config)
    return apply_overrides(cfg, list(args.overrides) + list(flag_overrides))


def cmd_convert(args: argparse.Namespace) -> int:
    from livedance.motion.files import MOTION_OUTPUTS, load_motion, save_motion
    from livedance.motion.retarget import BUILTIN_MAPS, load_joint_map

    joint_map = None
    if args.map:
        joint_map = BUILTIN_MAPS.get(args.map) or load_joint_map(args.map)
    inputs = [Path(p) for p in args.inputs]
    out = Path(args.out)
    many = len(inputs) > 1 or out.is_dir() or not out.suffix
    if many:
        if out.suffix:
            raise LivedanceError(f"--out {out}: with several inputs, give a folder")
        out.mkdir(parents=True, exist_ok=True)
        ext = "." + args.format
    elif out.suffix.lower() not in MOTION_OUTPUTS:
        raise LivedanceError(f"--out {out}: expected one of {', '.join(MOTION_OUTPUTS)}")
    for src in inputs:
        motion = load_motion(src, fps=args.fps, joint_map=joint_map, ik=not args.no_ik)
        dst = out / (src.stem + ext) if many else out
        save_motion(motion, dst, unit=args.unit)
        if not args.quiet:
            print(f"{src} -> {dst}: {len(motion)} frames at {motion.fps:g} fps")
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    from livedance.info import describe_file, format_info

    for n, path in enumerate(args.files):
        info = describe_file(path)
        if args.json:
            print(json.dumps(info))
        else:
            print(("\n" if n else "") + format_info(info))
    return EXIT_OK


def cmd_config(args: argparse.Namespace) -> int:
    from livedance.config import to_toml

    print(to_toml(load_cli_config(args)), end="")
    return EXIT_OK


def cmd_devices(args: argparse.Namespace) -> int:
    from livedance.audio.device import list_input_devices

    devices = list_input_devices()
    if args.json:
        print(json.dumps({"audio_inputs": [vars(d) for d in devices]}))
        return EXIT_OK
    print("audio inputs:" if devices else "audio inputs: none found")
    for d in devices:
        mark = " (default)" if d.default else ""
        print(f"  [{d.index}] {d.name}{mark}: {d.hostapi}, {d.channels} ch, "
              f"{d.default_rate:g} Hz")
    return EXIT_OK


def cmd_features(args: argparse.Namespace) -> int:
    import numpy as np

    from livedance.features.extractor import extract_features

    cfg = load_cli_config(args, _rate_override(args))
    feats = extract_features(args.file, cfg.audio.sample_rate, cfg.features.fps,
                             tempo_min=cfg.features.tempo_min_bpm,
                             tempo_max=cfg.features.tempo_max_bpm)
    np.save(args.out, feats)
    print(f"{args.file} -> {args.out}: {feats.shape[0]} frames x {feats.shape[1]} features "
          f"at {cfg.features.fps} fps")
    return EXIT_OK


def cmd_beats(args: argparse.Namespace) -> int:
    from livedance.audio.filesource import read_audio
    from livedance.features.extractor import track_audio

    cfg = load_cli_config(args, _rate_override(args))
    audio = read_audio(args.file, cfg.audio.sample_rate)
    rep = track_audio(audio, cfg.audio.sample_rate, cfg.features.fps,
                      cfg.features.tempo_min_bpm, cfg.features.tempo_max_bpm)
    out = {"tempo_bpm": round(rep.tempo_bpm, 2), "beats": [round(b, 4) for b in rep.beats],
           "onsets": [round(o, 4) for o in rep.onsets]}
    if args.out:
        Path(args.out).write_text(json.dumps(out))
    if args.json:
        print(json.dumps(out))
    else:
        print(f"tempo {out['tempo_bpm']} BPM, {len(out['beats'])} beats, "
              f"{len(out['onsets'])} onsets")
        print("beats:", " ".join(f"{b:.3f}" for b in out["beats"]))
    return EXIT_OK


def _rate_override(args: argparse.Namespace) -> list[str]:
    rate = getattr(args, "sample_rate", None)
    return [f"audio.sample_rate={rate}"] if rate else []


def cmd_bench(args: argparse.Namespace) -> int:
    if args.target == "features":
        from livedance.features.bench import format_bench, run_bench

        music = Path(args.music) if args.music else _default_music_dir()
        res = run_bench(music, quick=args.quick)
        print(json.dumps(res) if args.json else format_bench(res))
        return EXIT_OK
    if args.target == "model":
        from livedance.model.bench import format_bench, run_bench

        res = run_bench(args.preset or None, quick=args.quick)
        print(json.dumps(res) if args.json else format_bench(res))
        return EXIT_OK
    raise LivedanceError(f"unknown benchmark {args.target!r}")


def _default_music_dir() -> Path | None:
    here = Path(__file__).resolve().parents[2] / "shared" / "data" / "music"
    return here if here.is_dir() else None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="livedance",
        description="Real-time music-to-dance engine: listens to music, dances a 3D "
                    "skeleton to it, streams poses over OSC.",
        epilog="Exit codes: 0 ok, 1 failure, 2 bad command line, 3 bad input, 4 bad config.")
    parser.add_argument("--version", action="version", version=f"livedance {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("convert", help="convert motion between AIST++ pkl, npz and BVH",
                       description="Convert motion files. BVH input is retargeted onto the "
                                   "SMPL skeleton (CMU and SMPL skeletons are recognised; "
                                   "others need --map).")
    p.add_argument("inputs", nargs="+", metavar="IN", help="input .pkl, .npz or .bvh file(s)")
    p.add_argument("--out", required=True, metavar="OUT",
                   help="output .npz/.bvh/.pkl file, or a folder when converting several")
    p.add_argument("--format", choices=("npz", "bvh", "pkl"), default="npz",
                   help="output type when --out is a folder (default npz)")
    p.add_argument("--fps", type=float, default=60.0, help="output frame rate (default 60)")
    p.add_argument("--map", metavar="NAME|FILE",
                   help="BVH joint map: 'cmu', 'smpl' or a JSON/TOML file of "
                        "smpl_joint = source_joint")
    p.add_argument("--unit", choices=("cm", "m", "mm"), default="cm",
                   help="length unit of written BVH (default cm: Maya/MotionBuilder; "
                        "import in Blender with scale 0.01)")
    p.add_argument("--no-ik", action="store_true",
                   help="retarget by rotations only, without solving limbs to the source's "
                        "wrists and ankles")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser("info", help="print what a motion, audio or model file holds")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.add_argument("--json", action="store_true", help="one JSON object per file")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("devices", help="list audio input devices")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser("features", help="compute the 35-dim music features of a file",
                       description="Runs the streaming feature extractor over a file "
                                   "(exactly the live computation) and saves (T, 35) "
                                   "float32 frames at the feature rate as .npy.")
    p.add_argument("file", metavar="FILE", help="audio file (wav, flac, ogg, mp3)")
    p.add_argument("--out", required=True, metavar="F.npy")
    p.add_argument("--sample-rate", type=int, help="engine sample rate (default from config)")
    _add_config_args(p)
    p.set_defaults(func=cmd_features)

    p = sub.add_parser("beats", help="track beats and tempo in a file as if live",
                       description="Runs the causal beat tracker over a file frame by frame "
                                   "and reports tempo, beat and onset times (seconds).")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--json", action="store_true",
                   help='print {"tempo_bpm": .., "beats": [..], "onsets": [..]}')
    p.add_argument("--out", metavar="FILE.json", help="also write the JSON to a file")
    p.add_argument("--sample-rate", type=int, help="engine sample rate (default from config)")
    _add_config_args(p)
    p.set_defaults(func=cmd_beats)

    p = sub.add_parser("bench", help="benchmarks that print figures",
                       description="features: per-frame extraction cost and beat-tracker "
                                   "accuracy against plain aubio and librosa. model: FACT "
                                   "step latency per preset (onnxruntime fp32/int8, torch "
                                   "eager), sustainable fps per stride, weight sizes.")
    p.add_argument("target", choices=("features", "model"))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="fewer, shorter clips")
    p.add_argument("--preset", action="append", metavar="NAME",
                   help="model presets to time (repeatable; default live and paper)")
    p.add_argument("--music", metavar="DIR", help="folder with the shared music "
                   "(default: ../shared/data/music next to the checkout)")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("config", help="print the effective configuration as TOML")
    _add_config_args(p)
    p.set_defaults(func=cmd_config)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return EXIT_OK
    try:
        return func(args)
    except LivedanceError as exc:
        print(f"livedance {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return EXIT_FAILURE
