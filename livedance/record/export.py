"""`livedance export-motion`: a take or a motion file to BVH (Blender imports it),
AIST++-style npz (smpl_poses axis-angle, smpl_trans) or CSV of joint positions (one row
per frame: frame, time, then x y z per SMPL joint in metres; TouchDesigner's Table DAT).

A crew's take holds every dancer: `dancer` picks one (1, the default, is dancer 1), and
`all_dancers` writes one file per dancer beside OUT, named OUT-dancerK (dance.bvh ->
dance-dancer1.bvh, dance-dancer2.bvh, ...). Each dancer's motion is where it danced on the
stage (its place in the formation is in its root translation and positions)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.motion.bvh import write_bvh
from livedance.motion.files import load_motion, save_motion
from livedance.motion.rigs import RIGS, rig_bvh
from livedance.motion.skeleton import SMPL_JOINT_NAMES
from livedance.record.session import open_session

FORMATS = (".bvh", ".npz", ".csv")


def dancer_path(out: Path, k: int) -> Path:
    """Dancer k's file of an --all export: OUT's name with -dancerK before the suffix."""
    return out.with_name(f"{out.stem}-dancer{k}{out.suffix}")


def write_csv(positions: np.ndarray, fps: float, out: Path) -> None:
    cols = ["frame", "time"] + [f"{n}_{a}" for n in SMPL_JOINT_NAMES for a in "xyz"]
    t = np.arange(len(positions)) / fps
    data = np.column_stack([np.arange(len(positions)), t, positions.reshape(len(positions), -1)])
    fmt = ["%d", "%.6f"] + ["%.6f"] * (data.shape[1] - 2)
    np.savetxt(out, data, delimiter=",", header=",".join(cols), comments="", fmt=fmt)


def export_motion(
    src: str | Path,
    out: str | Path,
    skeleton: str = "smpl",
    dancer: int = 1,
    all_dancers: bool = False,
) -> str:
    """Write `src` (a take, a recording folder's newest take, or a motion file) to `out`;
    BVH on `skeleton` (smpl, mixamo, vrm: motion/rigs.py); dancer `dancer` of a crew's
    take, or with `all_dancers` each dancer to its own file (dancer_path)."""

    out = Path(out)
    ext = out.suffix.lower()
    if ext not in FORMATS:
        raise InputError(f"--out {out}: expected one of {', '.join(FORMATS)}")
    if skeleton not in RIGS:
        raise InputError(f"--skeleton {skeleton!r}: expected one of {', '.join(RIGS)}")
    if skeleton != "smpl" and ext != ".bvh":
        raise InputError(
            f"--skeleton {skeleton}: only BVH carries another rig's joints (--out {out} is {ext})"
        )
    p = Path(src)
    lines = []
    if not p.is_dir():  # a motion file: one dancer
        if dancer != 1:
            raise InputError(f"--dancer {dancer}: {p} is a motion file: it holds one dancer")
        dst = dancer_path(out, 1) if all_dancers else out
        motion = load_motion(p)
        _write(motion, None, dst, skeleton)
        return _said(str(p), " dancer 1" if all_dancers else "", dst, motion, skeleton, None)
    take = open_session(p)
    n = take.dancers
    if not 1 <= dancer <= n:
        raise InputError(
            f"--dancer {dancer}: {take.path} holds {n} dancer{'s' if n > 1 else ''} (1 to {n})"
        )
    damage = take.describe_damage()
    for k in range(1, n + 1) if all_dancers else (dancer,):
        dst = dancer_path(out, k) if all_dancers else out
        motion = take.motion(k)
        _write(motion, take.positions(k), dst, skeleton)
        who = f" dancer {k}" if n > 1 or all_dancers else ""
        lines.append(_said(str(take.path), who, dst, motion, skeleton, damage))
    return "\n".join(lines)


def _write(motion, positions: np.ndarray | None, out: Path, skeleton: str) -> None:
    if out.suffix.lower() == ".csv":
        write_csv(positions if positions is not None else motion.joints(), motion.fps, out)
    elif skeleton != "smpl":
        write_bvh(rig_bvh(motion.rotations, motion.trans, motion.fps, skeleton), out)
    else:
        save_motion(motion, out)


def _said(label: str, who: str, out: Path, motion, skeleton: str, damage: str | None) -> str:
    return (
        f"{label}{who} -> {out}: {len(motion)} frames at {motion.fps:g} fps"
        + (f", {skeleton} skeleton" if skeleton != "smpl" else "")
        + (f" (note: {damage})" if damage else "")
    )
