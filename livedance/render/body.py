"""The stylised body: which capsule segments make the dancer from the 24 SMPL joints, their
radii, and the unit capsule mesh the body shader bends onto each segment."""

from __future__ import annotations

import numpy as np

from livedance.motion.skeleton import SMPL_JOINT_NAMES, SMPL_PARENTS

_J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}

# (radius at the parent, radius at the child) of the bone that ends at each joint (metres).
_BONE_RADII = {
    "hip": (0.075, 0.075),
    "spine1": (0.115, 0.105),
    "knee": (0.075, 0.055),
    "spine2": (0.105, 0.115),
    "ankle": (0.052, 0.042),
    "spine3": (0.115, 0.12),
    "foot": (0.042, 0.034),
    "neck": (0.05, 0.045),
    "collar": (0.055, 0.05),
    "head": (0.045, 0.05),
    "shoulder": (0.05, 0.048),
    "elbow": (0.045, 0.037),
    "wrist": (0.036, 0.03),
    "hand": (0.03, 0.036),
}
HEAD_RADIUS = 0.105
HEAD_LIFT = 0.085  # head sphere centre above the head joint, along neck->head

BONES = np.array([(SMPL_PARENTS[j], j) for j in range(1, len(SMPL_JOINT_NAMES))], np.int32)
BONE_RADII = np.array(
    [
        _BONE_RADII[SMPL_JOINT_NAMES[j].replace("left_", "").replace("right_", "")]
        for j in BONES[:, 1]
    ],
    np.float32,
)
N_SEGMENTS = len(BONES) + 1  # the bones and the head sphere

# Joints whose soft shadow falls on the floor (feet, ankles, hands, pelvis, head).
SHADOW_JOINTS = np.array(
    [
        _J[n]
        for n in (
            "left_foot",
            "right_foot",
            "left_ankle",
            "right_ankle",
            "left_hand",
            "right_hand",
            "pelvis",
            "head",
        )
    ],
    np.int32,
)
SHADOW_RADII = np.array([0.09, 0.09, 0.08, 0.08, 0.06, 0.06, 0.22, 0.14], np.float32)
# Joints that leave trails.
TRAIL_JOINTS = np.array(
    [_J[n] for n in ("left_hand", "right_hand", "left_foot", "right_foot")], np.int32
)


def segments(positions: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Instance data for the body shader: rows (ax, ay, az, bx, by, bz, ra, rb), one per
    bone plus the head sphere, from (24, 3) joint positions."""
    p = np.asarray(positions, np.float32)
    if out is None:
        out = np.empty((N_SEGMENTS, 8), np.float32)
    nb = len(BONES)
    out[:nb, 0:3] = p[BONES[:, 0]]
    out[:nb, 3:6] = p[BONES[:, 1]]
    out[:nb, 6:8] = BONE_RADII
    neck, head = p[_J["neck"]], p[_J["head"]]
    d = head - neck
    n = float(np.linalg.norm(d))
    up = d / n if n > 1e-6 else np.array([0.0, 1.0, 0.0], np.float32)
    c = head + up * HEAD_LIFT
    out[nb, 0:3] = c
    out[nb, 3:6] = c
    out[nb, 6:8] = HEAD_RADIUS
    return out


def capsule_mesh(ring: int = 16, cap_rings: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """A unit capsule as (vertices, triangle indices). Each vertex is (x, y, z, nx, ny, nz):
    z < 0 is the cap at the segment start, 0..1 the body, > 1 the cap at the end; the shader
    clamps z to 0..1 for the position along the bone and pushes out by the normal times the
    radius there."""
    phi = np.linspace(0, 2 * np.pi, ring, endpoint=False)
    rows = []
    # cap at a: theta from the pole (normal -z) to the equator
    for th in np.linspace(0, np.pi / 2, cap_rings + 1):
        rows.append((np.sin(th), -np.cos(th), -np.cos(th)))
    for th in np.linspace(np.pi / 2, np.pi, cap_rings + 1):
        rows.append((np.sin(th), -np.cos(th), 1.0 - np.cos(th)))
    corners = []
    for s, nz, z in rows:
        for ph in phi:
            nx, ny = s * np.cos(ph), s * np.sin(ph)
            corners.append((nx, ny, z, nx, ny, nz))
    verts = np.array(corners, np.float32)
    idx = []
    for r in range(len(rows) - 1):
        for k in range(ring):
            a, b = r * ring + k, r * ring + (k + 1) % ring
            c, d = a + ring, b + ring
            idx += [(a, c, b), (b, c, d)]
    return verts, np.array(idx, np.int32)
