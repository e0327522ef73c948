"""Retargeting a humanoid BVH onto the SMPL skeleton by a joint-name map.

Method: every SMPL joint takes the world rotation of the source joint it maps to, times a
constant rest-pose correction that turns the SMPL bone onto the source bone's rest
direction (two directions where a joint has a left and a right child, so the pelvis and
chest keep their twist). Bone directions therefore follow the source exactly; bone
lengths are SMPL's. The root translation is scaled by the ratio of SMPL's size to the
source skeleton's, then the clip is resampled (slerp) to the target frame rate.
Limbs are then solved by analytic two-bone IK so that wrists and ankles land where the
scaled source's do (feet stay planted) with elbows and knees bending towards the source's.
Both skeletons are expected y-up, facing +z, with the left side at +x (CMU and SMPL are).

A map may name only some SMPL joints (a source without toes, with one spine joint fewer,
without fingers): a SMPL joint without a source follows its parent (no local rotation of
its own), and rest directions are taken to the nearest mapped joint down the chain.
The pelvis, hips, knees, ankles, shoulders, elbows and wrists must be mapped.
"""

from __future__ import annotations

import json

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.motion.bvh import BvhMotion
from livedance.motion.kinematics import forward_kinematics
from livedance.motion.motion import SmplMotion
from livedance.motion.rotations import project_to_so3, rotation_between
from livedance.motion.skeleton import SMPL_JOINT_NAMES, SMPL_SKELETON, Skeleton

# CMU mocap database BVH (31 joints, Hips-rooted) -> SMPL.
CMU_MAP: dict[str, str] = {
    "pelvis": "Hips",
    "left_hip": "LeftUpLeg",
    "right_hip": "RightUpLeg",
    "spine1": "LowerBack",
    "left_knee": "LeftLeg",
    "right_knee": "RightLeg",
    "spine2": "Spine",
    "left_ankle": "LeftFoot",
    "right_ankle": "RightFoot",
    "spine3": "Spine1",
    "left_foot": "LeftToeBase",
    "right_foot": "RightToeBase",
    "neck": "Neck1",
    "left_collar": "LeftShoulder",
    "right_collar": "RightShoulder",
    "head": "Head",
    "left_shoulder": "LeftArm",
    "right_shoulder": "RightArm",
    "left_elbow": "LeftForeArm",
    "right_elbow": "RightForeArm",
    "left_wrist": "LeftHand",
    "right_wrist": "RightHand",
    "left_hand": "LeftHandIndex1",
    "right_hand": "RightHandIndex1",
}

# The "Daz/SecondLife" conversion of CMU (hip, abdomen, chest, lShldr, lThigh, ...), as
# in the CMU salsa captures: one spine joint fewer than SMPL, no toes. spine2 follows
# spine1, the toes follow the ankles, the hands follow the wrists (inferred).
DAZ_MAP: dict[str, str] = {
    "pelvis": "hip",
    "left_hip": "lThigh",
    "right_hip": "rThigh",
    "spine1": "abdomen",
    "left_knee": "lShin",
    "right_knee": "rShin",
    "spine3": "chest",
    "left_ankle": "lFoot",
    "right_ankle": "rFoot",
    "neck": "neck",
    "left_collar": "lCollar",
    "right_collar": "rCollar",
    "head": "head",
    "left_shoulder": "lShldr",
    "right_shoulder": "rShldr",
    "left_elbow": "lForeArm",
    "right_elbow": "rForeArm",
    "left_wrist": "lHand",
    "right_wrist": "rHand",
}

IDENTITY_MAP: dict[str, str] = {n: n for n in SMPL_JOINT_NAMES}

BUILTIN_MAPS: dict[str, dict[str, str]] = {"cmu": CMU_MAP, "daz": DAZ_MAP, "smpl": IDENTITY_MAP}


# A partial map must name at least these: the limbs' IK chains, the pelvis (root) and the
# size measure (legs).
def _some(names: Sequence[str], n: int = 12) -> str:
    """The first `n` names (each cut to 40 characters) for a message that stays short."""
    shown = ", ".join(x if len(x) <= 40 else x[:37] + "..." for x in names[:n])
    return shown + (f", ... ({len(names)} joints)" if len(names) > n else "")


# The longest clip a retarget makes: an hour at 60 FPS (about 400 MB of rotations).
MAX_OUTPUT_FRAMES = 216_000
REQUIRED_JOINTS = (
    "pelvis",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)

# Joints whose rest correction uses two directions: (main child, left child, right child).
_TWO_AXIS = {
    "pelvis": ("spine1", "left_hip", "right_hip"),
    "spine3": ("neck", "left_collar", "right_collar"),
}


def load_joint_map(path: str | Path) -> dict[str, str]:
    """A joint map file: JSON object or TOML table `[joints]` of SMPL name -> source name."""
    path = Path(path)
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except OSError as exc:
        raise InputError(f"{path}: cannot read joint map ({exc.strerror})") from None
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path}: not a valid joint map ({exc})") from None
    data = data.get("joints", data) if isinstance(data, dict) else data
    if not isinstance(data, dict) or not all(isinstance(v, str) for v in data.values()):
        raise InputError(f"{path}: expected a table of SMPL joint name = source joint name")
    return dict(data)


def detect_map(skeleton: Skeleton) -> dict[str, str] | None:
    """The built-in map whose source joints all exist in `skeleton`, if any."""
    names = set(skeleton.names)
    for joint_map in (IDENTITY_MAP, CMU_MAP, DAZ_MAP):
        if set(joint_map.values()) <= names:
            return joint_map
    return None


def inferred_joints(joint_map: Mapping[str, str]) -> list[str]:
    """SMPL joints a map leaves out: they follow their parents."""
    return [n for n in SMPL_JOINT_NAMES if n not in joint_map]


def _validate(joint_map: Mapping[str, str], source: Skeleton, where: str) -> list[int | None]:
    """Source joint index per SMPL joint; None where the map names no source joint."""
    unknown = [k for k in joint_map if k not in SMPL_JOINT_NAMES]
    if unknown:
        raise InputError(
            f"{where}: joint map names {unknown[0]!r}, which is not an SMPL joint "
            f"(SMPL joints: {', '.join(SMPL_JOINT_NAMES)})"
        )
    missing = [n for n in REQUIRED_JOINTS if n not in joint_map]
    if missing:
        raise InputError(
            f"{where}: joint map has no source joint for {', '.join(missing)} "
            f"(a map may leave out other joints, which then follow their "
            f"parents, but not these: {', '.join(REQUIRED_JOINTS)})"
        )
    idx: list[int | None] = []
    for smpl_name in SMPL_JOINT_NAMES:
        src = joint_map.get(smpl_name)
        if src is None:
            idx.append(None)
            continue
        if src not in source.names:
            raise InputError(
                f"{where}: joint map sends {smpl_name!r} to {src!r}, which the "
                f"source skeleton does not have (it has {_some(source.names)})"
            )
        idx.append(source.names.index(src))
    return idx


def _filled(idx: Sequence[int | None]) -> list[int]:
    """Every SMPL joint's source index, an unmapped joint taking its parent's (its source
    position is then its parent's: a bone of zero length)."""
    out: list[int] = []
    for j, i in enumerate(idx):
        out.append(out[SMPL_SKELETON.parents[j]] if i is None else i)
    return out


def _frame(primary: np.ndarray, lateral: np.ndarray) -> np.ndarray:
    a = primary / np.linalg.norm(primary)
    b = lateral - a * (a @ lateral)
    b = b / np.linalg.norm(b)
    return np.stack([a, b, np.cross(a, b)], axis=1)


def _mapped_child(j: int, mapped: list[bool]) -> int | None:
    """The first child of SMPL joint j, or the nearest mapped joint down that chain."""
    kids = SMPL_SKELETON.children(j)
    while kids:
        if mapped[kids[0]]:
            return kids[0]
        kids = SMPL_SKELETON.children(kids[0])
    return None


def rest_corrections(source: Skeleton, idx: list[int | None]) -> np.ndarray:
    """(24, 3, 3) rotations turning SMPL rest bones onto the source's rest bones."""
    mapped = [i is not None for i in idx]
    src_rest = source.rest_positions()[_filled(idx)]  # rest positions of the mapped joints
    smpl_rest = SMPL_SKELETON.rest_positions()
    corr = np.broadcast_to(np.eye(3), (24, 3, 3)).copy()
    for j, name in enumerate(SMPL_JOINT_NAMES):
        parent = SMPL_SKELETON.parents[j]
        kids = SMPL_SKELETON.children(j)
        if name in _TWO_AXIS:
            main, left, right = (SMPL_JOINT_NAMES.index(n) for n in _TWO_AXIS[name])
            d_src = src_rest[main] - src_rest[j]
            l_src = src_rest[left] - src_rest[right]
            d_smpl = smpl_rest[main] - smpl_rest[j]
            l_smpl = smpl_rest[left] - smpl_rest[right]
            if min(map(np.linalg.norm, (d_src, l_src))) > 1e-9:
                corr[j] = _frame(d_src, l_src) @ _frame(d_smpl, l_smpl).T
                continue
        kid = _mapped_child(j, mapped) if kids and mapped[j] else None
        if kid is not None:
            d_src = src_rest[kid] - src_rest[j]
            if np.linalg.norm(d_src) > 1e-9:
                corr[j] = rotation_between(smpl_rest[kid] - smpl_rest[j], d_src)
                continue
        if parent >= 0:  # a leaf, or a bone of zero length in the source: follow the parent
            corr[j] = corr[parent]
    return corr


# Bones (child, parent) of the two legs: the size measure, so that a scaled source stands
# on the floor with SMPL's legs and its ankles are within SMPL's reach.
_LEG_BONES = ((4, 1), (7, 4), (5, 2), (8, 5))


def skeleton_size(skeleton: Skeleton, idx: Sequence[int | None] | None = None) -> float:
    """Leg length (hip-knee-ankle, both legs) between the (mapped) joints at rest."""
    rest = skeleton.rest_positions()
    if idx is not None:
        rest = rest[_filled(idx)]
    return float(sum(np.linalg.norm(rest[c] - rest[p]) for c, p in _LEG_BONES))


def retarget_bvh(
    bvh: BvhMotion,
    joint_map: Mapping[str, str] | None = None,
    fps: float = 60.0,
    where: str = "bvh",
    ik: bool = True,
) -> SmplMotion:
    """Retarget a BVH clip onto SMPL; `joint_map` defaults to a detected built-in map.
    `ik` solves the limbs so end effectors follow the source (see module docstring)."""
    n_out = int((bvh.num_frames - 1) * bvh.frame_time * fps) + 1
    if n_out > MAX_OUTPUT_FRAMES:  # before the work: a crafted Frame Time asks for millions
        raise InputError(
            f"{where}: {bvh.num_frames} frames at {bvh.fps:g} fps make {n_out} frames at "
            f"{fps:g} fps; at most {MAX_OUTPUT_FRAMES} ({MAX_OUTPUT_FRAMES / fps / 60:.0f} min)"
        )
    if joint_map is None:
        joint_map = detect_map(bvh.skeleton)
        if joint_map is None:
            raise InputError(
                f"{where}: no built-in joint map fits this skeleton (joints: "
                f"{_some(bvh.skeleton.names)}); give one with --map FILE"
            )
    raw_idx = _validate(joint_map, bvh.skeleton, where)
    idx = _filled(raw_idx)
    scale = skeleton_size(SMPL_SKELETON) / skeleton_size(bvh.skeleton, idx)
    pos, glob = bvh.forward_kinematics()
    corr = rest_corrections(bvh.skeleton, raw_idx)
    g = glob[:, idx] @ corr  # (F, 24, 3, 3) SMPL world rotations
    for j, i in enumerate(raw_idx):  # unmapped: the parent's world rotation (local identity)
        if i is None:
            g[:, j] = g[:, SMPL_SKELETON.parents[j]]
    local = np.empty_like(g)
    local[:, 0] = g[:, 0]
    parents = list(SMPL_SKELETON.parents[1:])
    local[:, 1:] = np.swapaxes(g[:, parents], -1, -2) @ g[:, 1:]
    trans = pos[:, idx[0]] * scale - SMPL_SKELETON.offsets[0]
    local = project_to_so3(local)
    if ik and dict(joint_map) != IDENTITY_MAP:  # the same skeleton needs no IK
        local = solve_limbs(
            local, trans, limb_targets(local, trans, pos[:, idx] * scale, bvh.skeleton, idx, scale)
        )
    motion = SmplMotion(local, trans, bvh.fps).resample(fps)
    motion.inferred = tuple(inferred_joints(joint_map))
    return motion


# (chain root, middle, end) of the four limbs, SMPL indices: arms, then legs.
LIMBS = ((16, 18, 20), (17, 19, 21), (1, 4, 7), (2, 5, 8))


def limb_targets(
    local: np.ndarray,
    trans: np.ndarray,
    src: np.ndarray,
    source: Skeleton,
    idx: list[int],
    scale: float,
) -> np.ndarray:
    """(F, 4, 2, 3) world targets (end, middle) per limb from the scaled source joints `src`.

    Legs take the source's absolute positions (feet stay where the source's feet are).
    Arms take the source's shoulder-to-wrist vector scaled to SMPL's arm length and placed
    at SMPL's shoulder: torsos differ too much between skeletons for absolute targets.
    """
    pos = forward_kinematics(local, trans, SMPL_SKELETON)[0]
    smpl_rest = SMPL_SKELETON.rest_positions()
    src_rest = source.rest_positions()[idx] * scale
    out = np.empty((local.shape[0], 4, 2, 3))
    for n, (a, b, c) in enumerate(LIMBS):
        if n < 2:
            ratio = (
                np.linalg.norm(smpl_rest[b] - smpl_rest[a])
                + np.linalg.norm(smpl_rest[c] - smpl_rest[b])
            ) / max(
                np.linalg.norm(src_rest[b] - src_rest[a])
                + np.linalg.norm(src_rest[c] - src_rest[b]),
                1e-9,
            )
            out[:, n, 0] = pos[:, a] + (src[:, c] - src[:, a]) * ratio
            out[:, n, 1] = pos[:, a] + (src[:, b] - src[:, a]) * ratio
        else:
            out[:, n, 0], out[:, n, 1] = src[:, c], src[:, b]
    return out


def solve_limbs(local: np.ndarray, trans: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Two-bone IK on each limb of LIMBS: the end joint goes to `targets[:, n, 0]` (clamped
    to the limb's reach), the middle joint bends towards `targets[:, n, 1]`; the end joint
    keeps its world rotation."""
    local = local.copy()
    pos, glob = forward_kinematics(local, trans, SMPL_SKELETON)
    parents = SMPL_SKELETON.parents
    for n, (a, b, c) in enumerate(LIMBS):
        pa, pb, pc = pos[:, a], pos[:, b], pos[:, c]
        l1 = np.linalg.norm(pb - pa, axis=-1, keepdims=True)
        l2 = np.linalg.norm(pc - pb, axis=-1, keepdims=True)
        to_t = targets[:, n, 0] - pa
        dist = np.linalg.norm(to_t, axis=-1, keepdims=True)
        u = to_t / np.maximum(dist, 1e-9)
        d = np.clip(dist, np.abs(l1 - l2) + 1e-4, l1 + l2 - 1e-4)
        # Bend plane: towards the source's middle joint, else the current middle joint.
        pole = targets[:, n, 1] - pa
        v = pole - np.sum(pole * u, -1, keepdims=True) * u
        cur = (pb - pa) - np.sum((pb - pa) * u, -1, keepdims=True) * u
        v = np.where(np.linalg.norm(v, axis=-1, keepdims=True) > 1e-6, v, cur)
        v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)
        cos_a = np.clip((l1**2 + d**2 - l2**2) / (2 * l1 * d), -1.0, 1.0)
        new_b = pa + l1 * (cos_a * u + np.sqrt(1 - cos_a**2) * v)
        new_c = pa + d * u
        ra = rotation_between(pb - pa, new_b - pa)
        ga = ra @ glob[:, a]
        bone_bc = (ra @ (pc - pb)[..., None])[..., 0]  # middle->end bone after the first turn
        gb = rotation_between(bone_bc, new_c - new_b) @ ra @ glob[:, b]
        local[:, a] = np.swapaxes(glob[:, parents[a]], -1, -2) @ ga
        local[:, b] = np.swapaxes(ga, -1, -2) @ gb
        local[:, c] = np.swapaxes(gb, -1, -2) @ glob[:, c]
    return project_to_so3(local)
