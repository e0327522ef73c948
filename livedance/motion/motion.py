"""`SmplMotion`: a clip of SMPL poses (local rotations + root translation) at a frame rate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from livedance.errors import InputError
from livedance.motion.kinematics import forward_kinematics
from livedance.motion.rotations import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    quaternion_to_matrix,
    slerp,
)
from livedance.motion.skeleton import NUM_SMPL_JOINTS, SMPL_MIRROR, SMPL_SKELETON
from livedance.motion.vector import from_motion_vector, to_motion_vector


@dataclass
class SmplMotion:
    """SMPL motion: `rotations` (T, 24, 3, 3) local, `trans` (T, 3) pelvis position in metres."""

    rotations: np.ndarray
    trans: np.ndarray
    fps: float = 60.0
    # SMPL joints a retargeting map left out (they follow their parents); provenance only.
    inferred: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.rotations = np.asarray(self.rotations, dtype=np.float64)
        self.trans = np.asarray(self.trans, dtype=np.float64)
        t = self.rotations.shape[0] if self.rotations.ndim else 0
        if self.rotations.shape != (t, NUM_SMPL_JOINTS, 3, 3):
            raise ValueError(f"rotations: expected shape (T, 24, 3, 3), got {self.rotations.shape}")
        if self.trans.shape != (t, 3):
            raise ValueError(f"trans: expected shape ({t}, 3), got {self.trans.shape}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps: expected a positive number, got {self.fps}")

    @classmethod
    def from_axis_angle(
        cls, poses: np.ndarray, trans: np.ndarray, fps: float = 60.0, source: str = "motion"
    ) -> SmplMotion:
        """From axis-angle `poses` (T, 72) or (T, 24, 3); `source` names the input in errors."""
        poses = np.asarray(poses, dtype=np.float64)
        trans = np.asarray(trans, dtype=np.float64)
        if poses.ndim == 2 and poses.shape[1] == 72:
            poses = poses.reshape(-1, 24, 3)
        if poses.ndim != 3 or poses.shape[1:] != (24, 3):
            raise InputError(f"{source}: smpl_poses has shape {poses.shape}, expected (T, 72)")
        if trans.shape != (poses.shape[0], 3):
            raise InputError(
                f"{source}: smpl_trans has shape {trans.shape}, expected "
                f"({poses.shape[0]}, 3) to match smpl_poses"
            )
        check_finite(poses, f"{source}: smpl_poses")
        check_finite(trans, f"{source}: smpl_trans")
        return cls(axis_angle_to_matrix(poses), trans, fps)

    @classmethod
    def from_vector(cls, vec: np.ndarray, fps: float = 60.0) -> SmplMotion:
        trans, rots = from_motion_vector(vec)
        return cls(rots, trans, fps)

    def __len__(self) -> int:
        return self.rotations.shape[0]

    @property
    def duration(self) -> float:
        return len(self) / self.fps

    @property
    def poses(self) -> np.ndarray:
        """Axis-angle poses (T, 72), the AIST++ `smpl_poses` layout."""
        return matrix_to_axis_angle(self.rotations).reshape(len(self), 72)

    def joints(self) -> np.ndarray:
        """World joint positions (T, 24, 3)."""
        return forward_kinematics(self.rotations, self.trans, SMPL_SKELETON)[0]

    def vector(self) -> np.ndarray:
        """The FACT motion vector (T, 219)."""
        return to_motion_vector(self.trans, self.rotations)

    def slice(self, start: int, stop: int | None = None) -> SmplMotion:
        return SmplMotion(self.rotations[start:stop], self.trans[start:stop], self.fps)

    def resample(self, fps: float) -> SmplMotion:
        """Resample to `fps`: slerp between neighbouring frames, linear for translation."""
        if len(self) < 2 or abs(fps - self.fps) < 1e-9:
            return SmplMotion(self.rotations.copy(), self.trans.copy(), fps)
        n_out = int(np.floor((len(self) - 1) * fps / self.fps + 1e-9)) + 1
        return self.sample(np.arange(n_out) * (self.fps / fps), fps)

    def sample(self, positions: np.ndarray, fps: float | None = None) -> SmplMotion:
        """Poses at fractional frame `positions` (clamped to the clip): slerp for rotations,
        linear for translation. The result is a clip at `fps` (default: this clip's)."""
        src = np.clip(np.asarray(positions, dtype=np.float64), 0, len(self) - 1)
        if len(self) < 2:
            idx = np.zeros(len(src), dtype=int)
            return SmplMotion(self.rotations[idx], self.trans[idx], fps or self.fps)
        i0 = np.minimum(np.floor(src).astype(int), len(self) - 2)
        w = src - i0
        n_out = len(src)
        q = matrix_to_quaternion(self.rotations)
        qi = slerp(q[i0], q[i0 + 1], np.broadcast_to(w[:, None], (n_out, NUM_SMPL_JOINTS)))
        trans = self.trans[i0] * (1 - w[:, None]) + self.trans[i0 + 1] * w[:, None]
        return SmplMotion(quaternion_to_matrix(qi), trans, fps or self.fps)

    def mirrored(self) -> SmplMotion:
        """Left/right mirror across the x = 0 plane (the body's sagittal plane)."""
        flip = np.diag([-1.0, 1.0, 1.0])
        rots = flip @ self.rotations[:, list(SMPL_MIRROR)] @ flip
        trans = self.trans * np.array([-1.0, 1.0, 1.0])
        return SmplMotion(rots, trans, self.fps)


def check_finite(arr: np.ndarray, what: str) -> None:
    """Raise an InputError naming `what` and the first bad frame if `arr` holds NaN or inf."""
    bad = ~np.isfinite(arr)
    if bad.any():
        first = int(np.argwhere(bad)[0][0])
        raise InputError(f"{what}: {int(bad.sum())} NaN/inf values (first at frame {first})")
