"""Skeletons (joint names, parents, rest offsets) and the SMPL 24-joint body livedance uses.

Conventions: metres, y-up, right-handed, the body facing +z with its left side at +x.
A skeleton's rest pose has every local rotation at identity; `offsets[j]` is joint j's
position relative to its parent in that pose (the root's offset is its rest position).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SMPL_JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
)

SMPL_PARENTS: tuple[int, ...] = (
    -1,
    0,
    0,
    0,
    1,
    2,
    3,
    4,
    5,
    6,
    7,
    8,
    9,
    9,
    9,
    12,
    13,
    14,
    16,
    17,
    18,
    19,
    20,
    21,
)

# Parent-relative joint offsets of the gender-neutral SMPL template at zero shape (metres).
# The pelvis sits at the origin: `smpl_trans` is the pelvis position (the convention of
# AIST++ tools that skip the body model, e.g. EDGE and Bailando).
SMPL_OFFSETS = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.05858135, -0.08228004, -0.01766408],
        [-0.06030973, -0.09051332, -0.01354254],
        [0.00443945, 0.12440352, -0.03838522],
        [0.04345142, -0.38646945, 0.008037],
        [-0.04325663, -0.38368791, -0.00484304],
        [0.00448844, 0.1379564, 0.02682033],
        [-0.01479032, -0.42687458, -0.037428],
        [0.01905555, -0.4200455, -0.03456167],
        [-0.00226458, 0.05603239, 0.00285505],
        [0.04105436, -0.06028581, 0.12204243],
        [-0.03483987, -0.06210566, 0.13032329],
        [-0.0133902, 0.21163553, -0.03346758],
        [0.07170245, 0.11399969, -0.01889817],
        [-0.08295366, 0.11247234, -0.02370739],
        [0.01011321, 0.08893734, 0.05040987],
        [0.12292141, 0.04520509, -0.019046],
        [-0.11322832, 0.04685326, -0.00847207],
        [0.2553319, -0.01564902, -0.02294649],
        [-0.26012748, -0.01436928, -0.03126873],
        [0.26570925, 0.01269811, -0.00737473],
        [-0.26910836, 0.00679372, -0.00602676],
        [0.08669055, -0.01063603, -0.01559429],
        [-0.0887537, -0.00865157, -0.01010708],
    ]
)

NUM_SMPL_JOINTS = 24


@dataclass(frozen=True)
class Skeleton:
    """A kinematic tree. Joints are ordered so that every parent comes before its children."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray  # (J, 3)

    def __post_init__(self) -> None:
        n = len(self.names)
        if len(self.parents) != n or np.shape(self.offsets) != (n, 3):
            raise ValueError(
                f"skeleton: {n} names, {len(self.parents)} parents and offsets "
                f"of shape {np.shape(self.offsets)} do not agree"
            )
        for j, p in enumerate(self.parents):
            if (j == 0) != (p == -1) or p >= j:
                raise ValueError(
                    f"skeleton: joint {self.names[j]!r} has parent index {p}; "
                    "joint 0 must be the only root and parents must come first"
                )
        if len(set(self.names)) != n:
            raise ValueError("skeleton: joint names are not unique")

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}; joints are {', '.join(self.names)}") from None

    def children(self, j: int) -> list[int]:
        return [c for c, p in enumerate(self.parents) if p == j]

    def rest_positions(self) -> np.ndarray:
        """Joint positions (J, 3) in the rest pose."""
        pos = np.zeros((self.num_joints, 3))
        for j, p in enumerate(self.parents):
            pos[j] = self.offsets[j] + (pos[p] if p >= 0 else 0.0)
        return pos

    def bone_lengths(self) -> np.ndarray:
        """Distance of each joint from its parent (the root's is 0)."""
        lengths = np.linalg.norm(self.offsets, axis=1)
        lengths[0] = 0.0
        return lengths

    def scaled(self, factor: float) -> Skeleton:
        return Skeleton(self.names, self.parents, np.asarray(self.offsets) * factor)


SMPL_SKELETON = Skeleton(SMPL_JOINT_NAMES, SMPL_PARENTS, SMPL_OFFSETS)

# Left/right joint pairs, for mirroring.
SMPL_MIRROR = tuple(
    SMPL_JOINT_NAMES.index(
        n.replace("left_", "right_") if n.startswith("left_") else n.replace("right_", "left_")
    )
    for n in SMPL_JOINT_NAMES
)
