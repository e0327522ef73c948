"""Load and save SMPL motion by file extension: AIST++ .pkl, project .npz, .bvh."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from livedance.errors import InputError
from livedance.motion.aistpp import load_aistpp_pkl, save_aistpp_pkl
from livedance.motion.bvh import UNIT_SCALE, bvh_from_rotations, read_bvh, write_bvh
from livedance.motion.motion import SmplMotion
from livedance.motion.npzfile import load_npz, save_npz
from livedance.motion.retarget import retarget_bvh
from livedance.motion.skeleton import SMPL_SKELETON

MOTION_INPUTS = (".pkl", ".npz", ".bvh")
MOTION_OUTPUTS = (".npz", ".bvh", ".pkl")


def load_motion(
    path: str | Path,
    fps: float | None = None,
    joint_map: Mapping[str, str] | None = None,
    ik: bool = True,
) -> SmplMotion:
    """Read any supported motion file as SMPL motion, resampled to `fps` if given.

    A BVH is retargeted onto SMPL (see `livedance.motion.retarget`); one written by
    livedance (SMPL joint names) comes back unchanged.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".pkl":
        motion = load_aistpp_pkl(path)
    elif ext == ".npz":
        motion = load_npz(path)
    elif ext == ".bvh":
        bvh = read_bvh(path)
        motion = retarget_bvh(bvh, joint_map, fps=fps or 60.0, where=str(path), ik=ik)
    else:
        raise InputError(
            f"{path}: unsupported motion file type {ext or '(none)'}; "
            f"expected one of {', '.join(MOTION_INPUTS)}"
        )
    if len(motion) == 0:
        raise InputError(f"{path}: holds no frames")
    if fps is not None and abs(motion.fps - fps) > 1e-6:
        motion = motion.resample(fps)
    return motion


def save_motion(motion: SmplMotion, path: str | Path, unit: str = "cm") -> None:
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".npz":
        save_npz(motion, path)
    elif ext == ".bvh":
        if unit not in UNIT_SCALE:
            raise InputError(f"BVH unit {unit!r}: expected one of {', '.join(UNIT_SCALE)}")
        write_bvh(
            bvh_from_rotations(
                SMPL_SKELETON, motion.rotations, motion.trans, 1.0 / motion.fps, unit=unit
            ),
            path,
        )
    elif ext == ".pkl":
        save_aistpp_pkl(motion, path)
    else:
        raise InputError(
            f"{path}: cannot write {ext or '(no extension)'}; "
            f"expected one of {', '.join(MOTION_OUTPUTS)}"
        )
