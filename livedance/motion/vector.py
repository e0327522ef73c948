"""The FACT motion vector: 219 = root translation (3) + 24 row-major 3x3 local rotations."""

from __future__ import annotations

import numpy as np

from livedance.motion.rotations import project_to_so3
from livedance.motion.skeleton import NUM_SMPL_JOINTS

MOTION_DIM = 3 + NUM_SMPL_JOINTS * 9  # 219


def to_motion_vector(trans: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """(T, 3) translation and (T, 24, 3, 3) local rotations -> (T, 219)."""
    trans = np.asarray(trans)
    rotations = np.asarray(rotations)
    t = trans.shape[0]
    if trans.shape != (t, 3) or rotations.shape != (t, NUM_SMPL_JOINTS, 3, 3):
        raise ValueError(
            f"expected trans (T, 3) and rotations (T, 24, 3, 3), got "
            f"{trans.shape} and {rotations.shape}"
        )
    return np.concatenate([trans, rotations.reshape(t, -1)], axis=1)


def from_motion_vector(vec: np.ndarray, project: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(T, 219) -> translation (T, 3) and rotations (T, 24, 3, 3).

    Predicted matrices are generally not rotations; `project` maps each to the nearest one.
    """
    vec = np.asarray(vec, dtype=np.float64)
    if vec.ndim != 2 or vec.shape[1] != MOTION_DIM:
        raise ValueError(f"expected a motion vector of shape (T, {MOTION_DIM}), got {vec.shape}")
    rots = vec[:, 3:].reshape(-1, NUM_SMPL_JOINTS, 3, 3)
    return vec[:, :3].copy(), project_to_so3(rots) if project else rots.copy()
