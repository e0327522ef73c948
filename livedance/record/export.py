"""`livedance export-motion`: a take or a motion file to BVH (Blender imports it),
AIST++-style npz (smpl_poses axis-angle, smpl_trans) or CSV of joint positions (one row
per frame: frame, time, then x y z per SMPL joint in metres; TouchDesigner's Table DAT)."""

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


def load_any(src: str | Path):  # (SmplMotion, positions or None, label)
    p = Path(src)
    if p.is_dir():
        s = open_session(p)
        return s.motion(), s.positions(), str(s.path), s.describe_damage()

    return load_motion(p), None, str(p), None


def write_csv(positions: np.ndarray, fps: float, out: Path) -> None:
    cols = ["frame", "time"] + [f"{n}_{a}" for n in SMPL_JOINT_NAMES for a in "xyz"]
    t = np.arange(len(positions)) / fps
    data = np.column_stack([np.arange(len(positions)), t, positions.reshape(len(positions), -1)])
    fmt = ["%d", "%.6f"] + ["%.6f"] * (data.shape[1] - 2)
    np.savetxt(out, data, delimiter=",", header=",".join(cols), comments="", fmt=fmt)


def export_motion(src: str | Path, out: str | Path, skeleton: str = "smpl") -> str:
    """Write `src` (a take, a recording folder's newest take, or a motion file) to `out`;
    BVH on `skeleton` (smpl, mixamo, vrm: motion/rigs.py)."""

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
    motion, positions, label, damage = load_any(src)
    if ext == ".csv":
        write_csv(positions if positions is not None else motion.joints(), motion.fps, out)
    elif skeleton != "smpl":
        write_bvh(rig_bvh(motion.rotations, motion.trans, motion.fps, skeleton), out)
    else:
        save_motion(motion, out)
    msg = f"{label} -> {out}: {len(motion)} frames at {motion.fps:g} fps" + (
        f", {skeleton} skeleton" if skeleton != "smpl" else ""
    )
    return msg + (f" (note: {damage})" if damage else "")
