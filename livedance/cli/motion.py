"""`livedance` commands for motion files: convert (BVH retargeted onto SMPL), info,
export-motion (takes and motion to BVH, npz or CSV; Mixamo and VRM rigs)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from livedance.cli.common import number
from livedance.errors import (
    EXIT_OK,
    LivedanceError,
    UsageError,
)
from livedance.info import describe_file, format_info
from livedance.model.defaults import DEFAULT_SEED, seed_names
from livedance.motion.files import MOTION_OUTPUTS, load_motion, save_motion
from livedance.motion.retarget import BUILTIN_MAPS, load_joint_map
from livedance.record.export import export_motion
from livedance.render.avatar import avatar_info, is_avatar_spec, load_avatar
from livedance.render.avatar import describe as describe_avatar


def cmd_convert(args: argparse.Namespace) -> int:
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
            if motion.inferred:
                print(
                    f"  inferred from their parents (no source joint): {', '.join(motion.inferred)}"
                )
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    if args.seeds:
        for name in seed_names():
            print(name + (" (default)" if name == DEFAULT_SEED else ""))
        return EXIT_OK
    if not args.files:
        raise UsageError("give FILE... (or --seeds)")
    for n, path in enumerate(args.files):
        if is_avatar_spec(path):  # a character for the stage: its bones and their mapping
            av = load_avatar(path)
            if args.json:
                print(json.dumps(avatar_info(av)))
            else:
                print(("\n" if n else "") + describe_avatar(av))
            continue
        info = describe_file(path)
        if args.json:
            print(json.dumps(info))
        else:
            print(("\n" if n else "") + format_info(info))
    return EXIT_OK


def cmd_export_motion(args: argparse.Namespace) -> int:
    print(export_motion(args.source, args.out, args.skeleton, args.dancer, args.all))
    return EXIT_OK


def _dancer(text: str) -> int:
    """--dancer K: a whole number 1 or more (the take says how many it holds)."""
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a dancer number (1, 2, ...)") from None
    if k < 1:
        raise argparse.ArgumentTypeError(f"{k}: dancers are numbered from 1")
    return k


def register(sub) -> None:  # argparse's subparsers action
    p = sub.add_parser(
        "convert",
        help="convert motion between AIST++ pkl, npz and BVH",
        description="Convert motion files. BVH input is retargeted onto the "
        "SMPL skeleton (CMU and SMPL skeletons are recognised; "
        "others need --map).",
    )
    p.add_argument("inputs", nargs="+", metavar="IN", help="input .pkl, .npz or .bvh file(s)")
    p.add_argument(
        "--out",
        required=True,
        metavar="OUT",
        help="output .npz/.bvh/.pkl file, or a folder when converting several",
    )
    p.add_argument(
        "--format",
        choices=("npz", "bvh", "pkl"),
        default="npz",
        help="output type when --out is a folder (default npz)",
    )
    p.add_argument(
        "--fps", type=number(above=0, hi=1000), default=60.0, help="output frame rate (default 60)"
    )
    p.add_argument(
        "--map",
        metavar="NAME|FILE",
        help="BVH joint map: 'cmu', 'smpl' or a JSON/TOML file of smpl_joint = source_joint",
    )
    p.add_argument(
        "--unit",
        choices=("cm", "m", "mm"),
        default="cm",
        help="length unit of written BVH (default cm: Maya/MotionBuilder; "
        "import in Blender with scale 0.01)",
    )
    p.add_argument(
        "--no-ik",
        action="store_true",
        help="retarget by rotations only, without solving limbs to the source's wrists and ankles",
    )
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser(
        "info",
        help="print what a motion, audio, model or avatar (.glb/.gltf/.vrm, mannequin) holds",
    )
    p.add_argument("files", nargs="*", metavar="FILE")
    p.add_argument("--seeds", action="store_true", help="list the named seed motions")
    p.add_argument("--json", action="store_true", help="one JSON object per file")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser(
        "export-motion",
        help="export a take or motion file to BVH, npz or CSV",
        description="BVH (Blender, MotionBuilder), AIST++-style npz "
        "(smpl_poses, smpl_trans), CSV of joint positions "
        "(TouchDesigner tables).",
    )
    p.add_argument(
        "source",
        metavar="DIR|NPZ",
        help="a recorded take (or --record folder) or a motion file (npz, bvh, pkl)",
    )
    p.add_argument("--out", required=True, metavar="OUT.bvh|OUT.npz|OUT.csv")
    p.add_argument(
        "--skeleton",
        default="smpl",
        choices=("smpl", "mixamo", "vrm"),
        help="BVH joint names and hierarchy: SMPL's, Mixamo's (mixamorig:Hips "
        "...) or VRM's humanoid bones (Hips, Spine, Chest ...); all three "
        "rest in a T-pose, so Blender's BVH import drives such a rig by "
        "name",
    )
    who = p.add_mutually_exclusive_group()
    who.add_argument(
        "--dancer",
        type=_dancer,
        default=1,
        metavar="K",
        help="a crew's take: export dancer K (default 1, the only one of a solo take)",
    )
    who.add_argument(
        "--all",
        action="store_true",
        help="a crew's take: every dancer, each to its own file named OUT-dancerK "
        "(dance.bvh -> dance-dancer1.bvh, dance-dancer2.bvh, ...)",
    )
    p.set_defaults(func=cmd_export_motion)
