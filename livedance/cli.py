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
