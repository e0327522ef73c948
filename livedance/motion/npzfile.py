"""The project's motion file: npz with `smpl_poses` (T, 72), `smpl_trans` (T, 3),
`joints` (T, 24, 3) and `fps`. The first two keys match AIST++, so its tools read it."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.motion.motion import SmplMotion, check_finite


def save_npz(motion: SmplMotion, path: str | Path) -> None:
    np.savez_compressed(
        Path(path),
        smpl_poses=motion.poses.astype(np.float32),
        smpl_trans=motion.trans.astype(np.float32),
        joints=motion.joints().astype(np.float32),
        fps=np.float32(motion.fps),
    )


def load_npz(path: str | Path) -> SmplMotion:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{path}: not a readable npz file ({exc})") from None
    missing = [k for k in ("smpl_poses", "smpl_trans") if k not in arrays]
    if missing:
        raise InputError(
            f"{path}: missing key(s) {', '.join(missing)}; found {', '.join(arrays) or 'none'}"
        )
    for k in ("smpl_poses", "smpl_trans", "joints", "fps"):
        if k in arrays and not np.issubdtype(arrays[k].dtype, np.number):
            raise InputError(f"{path}: {k} holds {arrays[k].dtype} values, expected numbers")
    fps = float(np.asarray(arrays.get("fps", 60.0)).reshape(-1)[0])
    if not np.isfinite(fps) or fps <= 0:
        raise InputError(f"{path}: fps must be a positive number, got {fps}")
    if "joints" in arrays:
        check_finite(arrays["joints"], f"{path}: joints")
    return SmplMotion.from_axis_angle(
        arrays["smpl_poses"], arrays["smpl_trans"], fps, source=str(path)
    )
