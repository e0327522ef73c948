"""A pose as the outputs take it (OSC, VMC, the window, the recorder), and the motion
vector made into one: rotations, forward kinematics, the energy control on the way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from livedance.motion.kinematics import forward_kinematics
from livedance.motion.rotations import (
    matrix_to_euler,
    matrix_to_quaternion,
    quaternion_to_matrix,
    slerp,
)
from livedance.motion.vector import from_motion_vector


@dataclass
class Pose:
    frame: int
    positions: np.ndarray  # (24, 3) world, metres
    quats: np.ndarray  # (24, 4) local, x y z w
    trans: np.ndarray  # (3,)
    euler: np.ndarray | None  # (24, 3) local, degrees, extrinsic xyz (TouchDesigner)
    held: bool  # no forecast for this frame: the last available pose was held
    seconds: float = 0.0  # the audio clock's time of `frame` (OSC's seconds)
    phase: float = 0.0  # the beat phase (0..1) when it was shown
    dancer: int = 1  # which dancer of the crew (1-based; a solo show has dancer 1 only)
    # A crew's tick: every dancer's pose, dancer 1's first (this pose is crew[0]); empty
    # for a solo show. Outputs that know crews send each; the rest send this one.
    crew: tuple[Pose, ...] = ()

    @property
    def dancers(self) -> tuple[Pose, ...]:
        """Every dancer's pose at this tick (just this one in a solo show)."""
        return self.crew or (self,)


def pose_from_vector(
    vec: np.ndarray,
    frame: int,
    held: bool,
    energy: float = 1.0,
    want_euler: bool = False,
    project: bool = False,
) -> Pose:
    # Forecast vectors are already projected onto rotations: no SVD on the tick, unless
    # the vector is a blend of two frames (beat sync between frames).
    trans, rots = from_motion_vector(vec[None], project=project)
    if abs(energy - 1.0) > 1e-6:  # scale each joint's rotation away from rest (not root)
        q = matrix_to_quaternion(rots[0, 1:])
        ident = np.zeros_like(q)
        ident[:, 3] = 1.0
        rots = rots.copy()
        rots[0, 1:] = quaternion_to_matrix(slerp(ident, q, energy))
    pos, _ = forward_kinematics(rots, trans)
    quats = matrix_to_quaternion(rots[0])
    euler = matrix_to_euler(rots[0], "xyz") if want_euler else None
    return Pose(
        frame,
        pos[0].astype(np.float32),
        quats.astype(np.float32),
        trans[0].astype(np.float32),
        euler,
        held,
    )


def poses_from_vectors(
    vecs: np.ndarray,
    frame: int,
    held: list[bool],
    energy: list[float],
    want_euler: bool = False,
    project: bool = False,
) -> list[Pose]:
    """`pose_from_vector` for several dancers' vectors (N, 219) at one tick, in one
    vectorised pass (a crew's tick: forward kinematics, projection and quaternions once
    for all, not once per dancer)."""
    trans, rots = from_motion_vector(vecs, project=project)
    for i, e in enumerate(energy):
        if abs(e - 1.0) > 1e-6:  # (as pose_from_vector: each joint's rotation from rest)
            q = matrix_to_quaternion(rots[i, 1:])
            ident = np.zeros_like(q)
            ident[:, 3] = 1.0
            rots[i, 1:] = quaternion_to_matrix(slerp(ident, q, e))
    pos, _ = forward_kinematics(rots, trans)
    quats = matrix_to_quaternion(rots).astype(np.float32)
    euler = matrix_to_euler(rots, "xyz") if want_euler else None
    pos32, trans32 = pos.astype(np.float32), trans.astype(np.float32)
    return [
        Pose(
            frame,
            pos32[i],
            quats[i],
            trans32[i],
            euler[i] if euler is not None else None,
            held[i],
        )
        for i in range(len(vecs))
    ]
