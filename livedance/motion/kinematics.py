"""Forward kinematics: local joint rotations and root translation to world positions."""

from __future__ import annotations

import numpy as np

from livedance.motion.skeleton import SMPL_SKELETON, Skeleton


def forward_kinematics(
    local_rotations: np.ndarray,
    root_translation: np.ndarray,
    skeleton: Skeleton = SMPL_SKELETON,
    local_translations: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint world positions (T, J, 3) and world rotations (T, J, 3, 3).

    `local_rotations` (T, J, 3, 3) rotate each joint relative to its parent; the root
    joint is placed at `root_translation` (T, 3) plus its rest offset. `local_translations`
    (T, J, 3), if given, are added to each joint's offset in its parent's frame (BVH
    position channels on non-root joints).
    """
    rots = np.asarray(local_rotations, dtype=np.float64)
    trans = np.asarray(root_translation, dtype=np.float64)
    t, j = rots.shape[0], skeleton.num_joints
    if rots.shape != (t, j, 3, 3):
        raise ValueError(f"local_rotations: expected shape (T, {j}, 3, 3), got {rots.shape}")
    if trans.shape != (t, 3):
        raise ValueError(f"root_translation: expected shape ({t}, 3), got {trans.shape}")
    offsets = np.broadcast_to(np.asarray(skeleton.offsets, dtype=np.float64), (t, j, 3))
    if local_translations is not None:
        offsets = offsets + local_translations
    pos = np.empty((t, j, 3))
    glob = np.empty((t, j, 3, 3))
    pos[:, 0] = trans + offsets[:, 0]
    glob[:, 0] = rots[:, 0]
    for k in range(1, j):
        p = skeleton.parents[k]
        glob[:, k] = glob[:, p] @ rots[:, k]
        pos[:, k] = pos[:, p] + np.einsum("tab,tb->ta", glob[:, p], offsets[:, k])
    return pos, glob
