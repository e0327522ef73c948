"""Target rigs for avatars: SMPL joints named as Mixamo's and as VRM's humanoid bones
(Unity's HumanBodyBones), one table each, and the SMPL motion re-expressed on them.

SMPL's rest pose is a T-pose, and so are Mixamo's and VRM's, so the local rotations carry
over bone for bone; only names, and the joints a rig lacks, change. SMPL's `left_hand` /
`right_hand` (the knuckles) have no bone in VRM's required set or in Mixamo's limbs (its
fingers start there), so they end the wrists as End Sites: no position moves. The same
VRM table names the bones of the live `vmc` OSC profile.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from livedance.errors import InputError
from livedance.motion.bvh import bvh_from_rotations
from livedance.motion.skeleton import SMPL_SKELETON, Skeleton

if TYPE_CHECKING:
    from livedance.motion.bvh import BvhMotion

VRM_BONES = {
    "pelvis": "Hips",
    "left_hip": "LeftUpperLeg",
    "right_hip": "RightUpperLeg",
    "spine1": "Spine",
    "left_knee": "LeftLowerLeg",
    "right_knee": "RightLowerLeg",
    "spine2": "Chest",
    "left_ankle": "LeftFoot",
    "right_ankle": "RightFoot",
    "spine3": "UpperChest",
    "left_foot": "LeftToes",
    "right_foot": "RightToes",
    "neck": "Neck",
    "left_collar": "LeftShoulder",
    "right_collar": "RightShoulder",
    "head": "Head",
    "left_shoulder": "LeftUpperArm",
    "right_shoulder": "RightUpperArm",
    "left_elbow": "LeftLowerArm",
    "right_elbow": "RightLowerArm",
    "left_wrist": "LeftHand",
    "right_wrist": "RightHand",
}
MIXAMO_PREFIX = "mixamorig:"  # as Mixamo's FBX downloads name them (Blender keeps it)
MIXAMO_BONES = {
    k: MIXAMO_PREFIX + v
    for k, v in {
        "pelvis": "Hips",
        "left_hip": "LeftUpLeg",
        "right_hip": "RightUpLeg",
        "spine1": "Spine",
        "left_knee": "LeftLeg",
        "right_knee": "RightLeg",
        "spine2": "Spine1",
        "left_ankle": "LeftFoot",
        "right_ankle": "RightFoot",
        "spine3": "Spine2",
        "left_foot": "LeftToeBase",
        "right_foot": "RightToeBase",
        "neck": "Neck",
        "left_collar": "LeftShoulder",
        "right_collar": "RightShoulder",
        "head": "Head",
        "left_shoulder": "LeftArm",
        "right_shoulder": "RightArm",
        "left_elbow": "LeftForeArm",
        "right_elbow": "RightForeArm",
        "left_wrist": "LeftHand",
        "right_wrist": "RightHand",
    }.items()
}
RIGS = {"smpl": None, "mixamo": MIXAMO_BONES, "vrm": VRM_BONES}


def rig_skeleton(rig: str) -> tuple[Skeleton, np.ndarray]:
    """(the rig's skeleton with SMPL's rest offsets, the SMPL joint index of each bone)."""
    if rig not in RIGS:
        raise InputError(f"--skeleton {rig!r}: expected one of {', '.join(RIGS)}")
    table = RIGS[rig]
    sk = SMPL_SKELETON
    if table is None:
        return sk, np.arange(len(sk.names))
    kept = [i for i, n in enumerate(sk.names) if n in table]
    where = {smpl: k for k, smpl in enumerate(kept)}
    parents = tuple(-1 if sk.parents[i] < 0 else where[sk.parents[i]] for i in kept)
    names = tuple(table[sk.names[i]] for i in kept)
    return Skeleton(names, parents, np.asarray(sk.offsets)[kept]), np.array(kept)


def rig_bvh(
    rotations: np.ndarray, trans: np.ndarray, fps: float, rig: str, unit: str = "cm"
) -> BvhMotion:
    """SMPL local rotations (F, 24, 3, 3) and root translation (F, 3) as a BVH on `rig`."""

    skel, kept = rig_skeleton(rig)
    return bvh_from_rotations(skel, np.asarray(rotations)[:, kept], trans, 1.0 / fps, unit=unit)
