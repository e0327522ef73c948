"""The pose side: the filters every shown pose passes through on the tick, in order.

1. energy: each joint's rotation scaled toward rest ([engine] energy, live); it acts on
   the rotations, so it is applied as the motion vector becomes a pose
   (`pose.pose_from_vector`). A change is eased in (ENERGY_EASE_S): a step from 0 to 2
   applied at once threw a hand 0.3-1.1 m in one frame;
2. the stage leash: the root eased back onto the stage (`leash.StageLeash`, [engine]
   stage_radius_m); what is shown only, never the model's history;
3. One Euro smoothing, when on ([output] smoothing, `smoothing.PoseSmoother`);
4. freeze: while on, the last pose out is shown again (`frozen`).

A new pose filter goes here, at its place in this list, and nowhere else.
"""

from __future__ import annotations

import numpy as np

from livedance.engine.controls import Controls
from livedance.engine.leash import StageLeash
from livedance.engine.pose import Pose, pose_from_vector, poses_from_vectors
from livedance.engine.smoothing import PoseSmoother
from livedance.motion.kinematics import forward_kinematics
from livedance.motion.rotations import matrix_to_euler, quaternion_to_matrix

ENERGY_EASE_S = 0.1  # time constant an energy change is eased in with (95 % in 0.3 s)


class PoseFilters:
    def __init__(self, fps: float) -> None:
        self.fps = fps
        self.leash = StageLeash(fps=fps)
        self.smoother: PoseSmoother | None = None
        self.last: Pose | None = None
        self.energy: float | None = None  # the energy shown now, easing to the asked one
        self._ease = 1.0 - float(np.exp(-1.0 / (fps * ENERGY_EASE_S)))

    def eased_energy(self, target: float) -> float:
        """This tick's energy on its way to `target` (the first tick: `target` itself)."""
        e = self.energy
        if e is None or abs(target - e) < 1e-3:
            e = target
        else:
            e += (target - e) * self._ease
        self.energy = e
        return e

    def frozen(self, c: Controls) -> Pose | None:
        """The pose to show again while frozen (None: not frozen, or nothing shown yet)."""
        return self.last if c.freeze else None

    def __call__(
        self,
        vec: np.ndarray,
        frame: int,
        held: bool,
        blend: bool,
        c: Controls,
        want_euler: bool = False,
        energy: float | None = None,
    ) -> Pose:
        """The pose shown for the motion vector `vec` (`blend`: a mix of two frames, its
        rotations need projecting) at audio frame `frame`; `energy` None: the controls'."""
        e = self.eased_energy(c.energy if energy is None else energy)
        pose = pose_from_vector(vec, frame, held, e, want_euler=want_euler, project=blend)
        return self.after_pose(pose, c)

    def after_pose(self, pose: Pose, c: Controls) -> Pose:
        """Steps 2-3 (the leash, smoothing) on a pose made from its vector (step 1)."""
        off = self.leash.update(pose.trans)
        if off.any():
            pose.positions += off
            pose.trans += off
        if c.smoothing:
            pose = self._smooth(pose, c)
        elif self.smoother is not None:
            self.smoother = None  # off: the next time it is on, it starts afresh
        self.last = pose
        return pose

    def _smooth(self, pose: Pose, c: Controls) -> Pose:
        if self.smoother is None:
            self.smoother = PoseSmoother(self.fps, c.smoothing_min_cutoff, c.smoothing_beta)
        sm = self.smoother
        sm.set(c.smoothing_min_cutoff, c.smoothing_beta)
        trans, quats = sm(pose.trans, pose.quats)
        rots = quaternion_to_matrix(quats)
        pos, _ = forward_kinematics(rots[None], trans[None])
        euler = matrix_to_euler(rots, "xyz") if pose.euler is not None else None
        return Pose(
            pose.frame,
            pos[0].astype(np.float32),
            quats.astype(np.float32),
            trans.astype(np.float32),
            euler,
            pose.held,
        )


def filter_many(
    filters: list[PoseFilters],
    vecs: np.ndarray,
    frame: int,
    held: list[bool],
    blend: bool,
    c: Controls,
    want_euler: bool,
    energy: list[float],
) -> list[Pose]:
    """The same filters, in the same order, for a crew's dancers (each its own leash and
    smoother), the vector-to-pose step done for all of them at once."""
    energy = [f.eased_energy(e) for f, e in zip(filters, energy, strict=True)]
    poses = poses_from_vectors(vecs, frame, held, energy, want_euler=want_euler, project=blend)
    return [f.after_pose(p, c) for f, p in zip(filters, poses, strict=True)]
