"""Skinned avatars for the stage: reading a glTF/GLB/VRM character (pygltflib), mapping its
bones to the SMPL joints, aligning its bind pose onto SMPL's rest, and the bone matrices
that pose it from the dancer's SMPL rotations. The drawing is render/stage.py's (the
linear blend skinning itself is in shaders/skin.glsl).

How a character is made to dance:
- Bones are mapped to SMPL joints by name (Unreal `upperarm_l`, Mixamo `mixamorig:LeftArm`,
  VRM humanoid `LeftUpperArm`, VRoid `J_Bip_L_UpperArm`, CMU and SMPL names: the table
  that matches most bones wins) or, in a `.vrm`, by its humanoid bone map (VRM 0.x
  `VRM` or 1.0 `VRMC_vrm` extension). A bone no SMPL joint maps to (fingers, twist
  bones, the root) follows its nearest mapped ancestor; a SMPL joint the avatar lacks
  adds no rotation of its own (its bones follow the parent joint's).
- Alignment, once at load, in the bind pose: the skeleton is turned to face +z with its
  left at +x and y up (from its hips, shoulders and head, so a model facing -z, or
  exported z-up, stands right), scaled so that its ankle-to-head height is SMPL's, fitted
  onto SMPL's trunk and legs (least squares; the arms left out so an A-pose does not
  tilt it), and every mapped bone is turned and moved onto SMPL's rest bone (so an
  A-pose becomes SMPL's T-pose and the joints sit where the dancer's are; the pelvis and
  collars, which rigs place differently, land where the hips, spine and arms start).
  The mesh follows by linear blend skinning with those corrections. The feet are then
  brought to the floor: what lies below the toe joints is pressed so the soles sit
  ANKLE_HEIGHT below the ankles (the dance data stands on ankles 5-6 cm up).
- Each frame, SMPL joint j with world rotation G_j at position p_j gives the matrix
  [G_j | p_j - G_j s_j] (s_j: SMPL's rest position); a bone takes the matrix of the
  joint it follows. The vertex shader blends 4 of them per vertex.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.motion.retarget import CMU_MAP, REQUIRED_JOINTS
from livedance.motion.rigs import MIXAMO_BONES, VRM_BONES
from livedance.motion.rotations import quaternion_to_matrix, rotation_between
from livedance.motion.skeleton import SMPL_JOINT_NAMES, SMPL_PARENTS, SMPL_SKELETON
from livedance.render.gltf_file import read_gltf

log = logging.getLogger(__name__)

MAX_BONES = 128  # the size of u_bones[] in shaders/skin.glsl
MAX_VERTICES = 200_000  # a bigger mesh is refused (its size named), never drawn slowly
MAX_TRIANGLES = 300_000
MAX_NODES = 10_000
MAX_TEXTURE_PIXELS = 4096 * 4096  # a bigger base colour texture is left out (unshaded)
ANKLE_HEIGHT = 0.07  # m: sole below the ankle joint (the data stands on ankles 5-6 cm up)
# The far mesh a crew's dancers small on screen are drawn with (simplified): vertices within
# one cell of this size (m, in the bind pose) are merged; a mannequin's 13.8k triangles
# become 4.2k, its silhouette 200-400 px tall the same to 1 % of its pixels.
FAR_CELL = 0.02

DATA_DIR = Path(__file__).resolve().parents[1] / "data" / "avatars"
BUILTIN = {"mannequin": "human-male.glb", "mannequin-female": "human-female.glb"}
CAPSULES = "capsules"
AVATAR_CHOICES = (*BUILTIN, CAPSULES)
SUFFIXES = (".glb", ".gltf", ".vrm")

_J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
# Without these the figure cannot dance: what a retarget needs (hips, legs, arms), the head.
REQUIRED = (*REQUIRED_JOINTS, "head")
SPINE = ("spine1", "spine2", "spine3")
_TRUNK_LEGS = {
    SMPL_JOINT_NAMES.index(n)
    for n in SMPL_JOINT_NAMES
    if not any(k in n for k in ("collar", "shoulder", "elbow", "wrist", "hand"))
}


def _sided(table: dict[str, str]) -> dict[str, str]:
    """{smpl name: bone name} with the right side made from the left (`_l` -> `_r` etc.)."""
    out = {}
    for k, v in table.items():
        out[k] = v
        if k.startswith("left_"):
            out["right_" + k[5:]] = (
                v.replace("Left", "Right") if "Left" in v else re.sub(r"_l$", "_r", v)
            )
    return out


UNREAL_BONES = _sided(
    {
        "pelvis": "pelvis",
        "spine1": "spine_01",
        "spine2": "spine_02",
        "spine3": "spine_03",
        "neck": "neck_01",
        "head": "head",
        "left_hip": "thigh_l",
        "left_knee": "calf_l",
        "left_ankle": "foot_l",
        "left_foot": "ball_l",
        "left_collar": "clavicle_l",
        "left_shoulder": "upperarm_l",
        "left_elbow": "lowerarm_l",
        "left_wrist": "hand_l",
        "left_hand": "middle_01_l",
    }
)
# SMPL's `hand` (the knuckles) is the middle finger's first bone where a rig has fingers.
NAME_TABLES: dict[str, dict[str, str]] = {
    "unreal": UNREAL_BONES,
    "mixamo": {
        **MIXAMO_BONES,
        "left_hand": "mixamorig:LeftHandMiddle1",
        "right_hand": "mixamorig:RightHandMiddle1",
    },
    "vrm": {**VRM_BONES, "left_hand": "LeftMiddleProximal", "right_hand": "RightMiddleProximal"},
    "cmu": dict(CMU_MAP),
    "smpl": {n: n for n in SMPL_JOINT_NAMES},
}


def normalise_name(name: str) -> str:
    """A bone name compared across rigs: no namespace (`mixamorig:`), VRoid's
    `J_Bip_L_` as `left`, lower case, letters and digits only."""
    n = name.rsplit(":", 1)[-1].lower()
    m = re.match(r"j_?bip_?([lrc])_?(.*)$", n)
    if m:
        n = {"l": "left", "r": "right", "c": ""}[m.group(1)] + m.group(2)
    return re.sub(r"[^a-z0-9]", "", n)


@dataclass
class Avatar:
    """A loaded character, aligned onto SMPL's rest pose (pelvis at the origin)."""

    name: str
    path: Path
    vertices: np.ndarray  # (N, 3) float32, bind pose aligned onto SMPL's rest
    normals: np.ndarray  # (N, 3) float32
    joints: np.ndarray  # (N, 4) float32 bone indices
    weights: np.ndarray  # (N, 4) float32, summing to 1
    shade: np.ndarray  # (N,) float32 material brightness 0..1 (the theme tints it)
    indices: np.ndarray  # (M, 3) uint32 triangles
    bone_names: list[str]  # the skin's joints, in the order `joints` indexes
    bone_joint: np.ndarray  # (B,) the SMPL joint each bone follows
    mapping: dict[str, str]  # SMPL joint -> the bone name mapped to it
    convention: str  # which name table (or the VRM humanoid map) mapped the bones
    scale: float  # the uniform scale applied to the file's metres
    source_vertices: np.ndarray = field(repr=False)  # (N, 3) the file's bind pose, only
    # turned, scaled and placed (no per-bone correction): what a rendered T-pose is
    # compared with
    notes: list[str] = field(default_factory=list)
    # A closed surface (nearly every edge shared by two triangles, wound alike): its back
    # faces are never seen, and the stage culls them (a sixth or so of a frame's time).
    closed: bool = False

    @property
    def missing(self) -> list[str]:
        """SMPL joints no bone maps to (each follows its parent)."""
        return [n for n in SMPL_JOINT_NAMES if n not in self.mapping]

    @property
    def triangles(self) -> int:
        return len(self.indices)


def resolve(spec: str) -> Path | None:
    """The file for an `[render] avatar` value: a built-in name, `capsules` (None) or a
    path; InputError when it is none of these."""
    s = str(spec).strip()
    if s == CAPSULES or not s:
        return None
    if s in BUILTIN:
        return DATA_DIR / BUILTIN[s]
    p = Path(s).expanduser()
    if not p.is_file():
        raise InputError(
            f"{s}: no such avatar file (give a .glb/.gltf/.vrm file, or one of "
            f"{', '.join(AVATAR_CHOICES)})"
        )
    return p


def is_avatar_spec(spec: str) -> bool:
    s = str(spec)
    return s in AVATAR_CHOICES or Path(s).suffix.lower() in SUFFIXES


# -- glTF reading --
_COMPONENT = {
    5120: np.int8,
    5121: np.uint8,
    5122: np.int16,
    5123: np.uint16,
    5125: np.uint32,
    5126: np.float32,
}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


class _Reader:
    """An avatar file read within bounds (render/gltf_file.py), and its accessors."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.file = read_gltf(path)
        self.g = self.file.gltf

    def accessor(self, index: int | None, what: str) -> np.ndarray:
        g, path = self.g, self.path
        try:
            a = g.accessors[index]  # type: ignore[index]
            dt = np.dtype(_COMPONENT[a.componentType])
            width = _WIDTH[a.type]
            view = a.bufferView
        except (IndexError, KeyError, TypeError):
            raise InputError(f"{path}: {what}: accessor {index} is missing or damaged") from None
        if not isinstance(a.count, int) or a.count < 0 or a.count > 4 * MAX_VERTICES * 4:
            raise InputError(f"{path}: {what}: {a.count} elements, not a count an avatar has")
        if view is None:
            raise InputError(f"{path}: {what}: accessor {index} has no buffer view")
        buf, lo, hi = self.file.view(view)
        item = dt.itemsize * width
        stride = g.bufferViews[view].byteStride or item
        if not isinstance(stride, int) or stride < item:
            raise InputError(f"{path}: {what}: byte stride {stride!r} is shorter than an item")
        start = lo + (a.byteOffset or 0)
        end = start + stride * max(a.count - 1, 0) + item
        if a.count and (start < lo or end > hi):
            raise InputError(f"{path}: {what}: data runs past the end of its buffer")
        if not a.count:
            return np.zeros((0, width), dt)
        raw = np.frombuffer(buf, np.uint8, count=end - start, offset=start)
        arr = np.ndarray((a.count, width), dt, buffer=raw, strides=(stride, dt.itemsize)).copy()
        if a.normalized and dt.kind in "ui":
            arr = arr.astype(np.float32) / float(2 ** (8 * dt.itemsize - (dt.kind == "i")) - 1)
        return arr


def _node_local(n) -> np.ndarray:
    if n.matrix:
        return np.asarray(n.matrix, np.float64).reshape(4, 4).T
    m = np.eye(4)
    if n.rotation:
        x, y, z, w = n.rotation
        m[:3, :3] = quaternion_to_matrix(np.array([x, y, z, w], np.float64))
    if n.scale:
        m[:3, :3] = m[:3, :3] * np.asarray(n.scale, np.float64)[None, :]
    if n.translation:
        m[:3, 3] = n.translation
    return m


def _world(g, path: Path) -> tuple[np.ndarray, list[int]]:
    """World matrices (nodes, 4, 4) and each node's parent (-1 for none); InputError for
    a node hierarchy that is not a tree (a node with two parents, or a cycle)."""
    n = len(g.nodes)
    if n > MAX_NODES:
        raise InputError(f"{path}: {n} nodes, more than an avatar may have ({MAX_NODES})")
    parent = [-1] * n
    for i, node in enumerate(g.nodes):
        for c in node.children or []:
            if not (isinstance(c, int) and 0 <= c < n) or parent[c] != -1 or c == i:
                raise InputError(f"{path}: node {i}'s children are not a tree (node {c})")
            parent[c] = i
    local = np.stack([_node_local(x) for x in g.nodes]) if n else np.zeros((0, 4, 4))
    world = np.zeros_like(local)
    done = np.zeros(n, bool)
    for i in range(n):
        chain = []
        a = i
        while a >= 0 and not done[a]:
            chain.append(a)
            if len(chain) > n:
                raise InputError(f"{path}: the node hierarchy has a cycle (at node {i})")
            a = parent[a]
        for k in reversed(chain):
            p = parent[k]
            world[k] = local[k] if p < 0 else world[p] @ local[k]
            done[k] = True
    return world, parent


def _vrm_humanoid(g) -> tuple[dict[str, int], str] | None:
    """{VRM humanoid bone name (lower case): node} from a VRM 1.0 or 0.x extension."""
    ext = g.extensions or {}
    v1 = ext.get("VRMC_vrm")
    if isinstance(v1, dict):
        bones = (v1.get("humanoid") or {}).get("humanBones") or {}
        if isinstance(bones, dict):
            out = {
                str(k).lower(): int(v["node"])
                for k, v in bones.items()
                if isinstance(v, dict) and isinstance(v.get("node"), int)
            }
            return out, "VRM 1.0 humanoid"
    v0 = ext.get("VRM")
    if isinstance(v0, dict):
        bones = (v0.get("humanoid") or {}).get("humanBones") or []
        if isinstance(bones, list):
            out = {
                str(b["bone"]).lower(): int(b["node"])
                for b in bones
                if isinstance(b, dict) and isinstance(b.get("node"), int) and "bone" in b
            }
            return out, "VRM 0.x humanoid"
    return None


def _map_bones(g, nodes: list[int]) -> tuple[dict[str, int], str]:
    """{SMPL joint: node} and the convention that gave it."""
    vrm = _vrm_humanoid(g)
    if vrm is not None and vrm[0]:
        table = NAME_TABLES["vrm"]
        by_name = {normalise_name(v): k for k, v in table.items()}
        out = {}
        for bone, node in vrm[0].items():
            j = by_name.get(normalise_name(bone))
            if j is not None and 0 <= node < len(g.nodes):
                out[j] = node
        return out, vrm[1]
    names: dict[str, int] = {}
    for i in nodes:
        nm = g.nodes[i].name
        if nm:
            names.setdefault(normalise_name(nm), i)
    best: tuple[dict[str, int], str] = ({}, "none")
    for conv, table in NAME_TABLES.items():
        hit = {j: names[normalise_name(b)] for j, b in table.items() if normalise_name(b) in names}
        if len(hit) > len(best[0]):
            best = (hit, conv)
    return best


def _frame(primary: np.ndarray, lateral: np.ndarray) -> np.ndarray:
    a = primary / np.linalg.norm(primary)
    b = lateral - a * (a @ lateral)
    b = b / np.linalg.norm(b)
    return np.stack([a, b, np.cross(a, b)], axis=1)


def _first_mapped_child(j: int, mapped: set[int]) -> int | None:
    kids = SMPL_SKELETON.children(j)
    while kids:
        if kids[0] in mapped:
            return kids[0]
        kids = SMPL_SKELETON.children(kids[0])
    return None


_TWO_AXIS = {_J["pelvis"]: ("spine1", "left_hip", "right_hip")}
SMPL_REST = SMPL_SKELETON.rest_positions()


def rest_corrections(q: np.ndarray, mapped: set[int]) -> np.ndarray:
    """(24, 3, 3): the rotation turning each avatar rest bone onto SMPL's rest bone (`q`:
    the avatar's joint positions, rows for mapped joints). Leaves take their parent's."""
    s = SMPL_REST
    corr = np.broadcast_to(np.eye(3), (24, 3, 3)).copy()
    for j in range(24):
        if j not in mapped:
            corr[j] = corr[SMPL_PARENTS[j]] if j else corr[j]
            continue
        if j in _TWO_AXIS:
            m, left, right = (_J[n] for n in _TWO_AXIS[j])
            if {m, left, right} <= mapped:
                corr[j] = (
                    _frame(s[m] - s[j], s[left] - s[right])
                    @ _frame(q[m] - q[j], q[left] - q[right]).T
                )
                continue
        kid = _first_mapped_child(j, mapped)
        if j == _J["spine3"] and _J["neck"] not in mapped:
            kid = _J["head"]
        d = None if kid is None else q[kid] - q[j]
        if d is not None and np.linalg.norm(d) > 1e-6:
            corr[j] = rotation_between(d, s[kid] - s[j])
        elif j:
            corr[j] = corr[SMPL_PARENTS[j]]
    return corr


def _material_shade(reader: _Reader, prim, uv: np.ndarray | None, n: int) -> np.ndarray:
    """Per-vertex brightness of the material (base colour factor times texture, if any)."""
    g = reader.g
    shade = np.ones(n, np.float32)
    try:
        mat = g.materials[prim.material] if prim.material is not None else None
    except (IndexError, TypeError):
        mat = None
    if mat is None or mat.pbrMetallicRoughness is None:
        return shade * 0.8
    pbr = mat.pbrMetallicRoughness
    lum = np.array([0.2126, 0.7152, 0.0722], np.float32)
    base = np.asarray(pbr.baseColorFactor or [1, 1, 1, 1], np.float32)[:3]
    shade *= float(base @ lum)
    tex = pbr.baseColorTexture
    if tex is not None and uv is not None:
        try:
            import io

            from PIL import Image

            img_def = g.images[g.textures[tex.index].source]
            if img_def.bufferView is not None:
                buf, lo, hi = reader.file.view(img_def.bufferView)
                im = Image.open(io.BytesIO(buf[lo:hi]))
                if im.width * im.height > MAX_TEXTURE_PIXELS:  # decoded lazily: not yet
                    raise ValueError(f"a {im.width}x{im.height} texture is too big to read")
                img = np.asarray(im.convert("RGB"), np.float32) / 255
                h, w = img.shape[:2]
                x = np.clip((uv[:, 0] % 1.0) * w, 0, w - 1).astype(int)
                y = np.clip((uv[:, 1] % 1.0) * h, 0, h - 1).astype(int)
                shade *= img[y, x] @ lum
        except Exception as exc:  # noqa: BLE001 - a texture we cannot read is left out
            log.debug("%s: texture not read: %s", reader.path, exc)
    return shade


def load_avatar(spec: str | Path, name: str | None = None) -> Avatar:
    """Load and align an avatar (a built-in name or a file); InputError naming the file
    and the reason when it cannot dance."""
    path = resolve(str(spec)) if not isinstance(spec, Path) else spec
    if path is None:
        raise InputError("capsules: not an avatar file")
    try:
        return _load(path, name or str(spec))
    except InputError:
        raise
    except (
        KeyError,
        IndexError,
        TypeError,
        ValueError,
        AttributeError,
        OverflowError,
        np.linalg.LinAlgError,
    ) as exc:
        # A field of the wrong kind somewhere in a damaged file.
        raise InputError(f"{path}: a damaged glTF ({type(exc).__name__}: {exc})") from None


def _load(path: Path, name: str) -> Avatar:
    reader = _Reader(path)
    g = reader.g
    world, parent = _world(g, path)
    skinned = [(i, n) for i, n in enumerate(g.nodes) if n.mesh is not None and n.skin is not None]
    if not skinned or not g.skins:
        raise InputError(f"{path}: has no skin (a skinned mesh is needed to dance)")
    # The bones: the union of the skins' joints.
    bone_nodes: list[int] = []
    bind: dict[int, np.ndarray] = {}
    skin_slots: dict[int, list[int]] = {}
    for si, skin in enumerate(g.skins):
        joints = list(skin.joints or [])
        if len(joints) > MAX_NODES:
            raise InputError(f"{path}: skin {si} lists {len(joints)} joints")
        if any(not (0 <= j < len(g.nodes)) for j in joints):
            raise InputError(f"{path}: skin {si} names a joint node that does not exist")
        if skin.inverseBindMatrices is not None:
            ibm = reader.accessor(skin.inverseBindMatrices, f"skin {si} inverse bind matrices")
            if ibm.shape != (len(joints), 16):
                raise InputError(f"{path}: skin {si}: inverse bind matrices do not match joints")
            inv = np.linalg.inv(ibm.astype(np.float64).reshape(-1, 4, 4).transpose(0, 2, 1))
        else:
            inv = world[joints]
        slots = []
        for k, j in enumerate(joints):
            if j not in bind:
                bind[j] = inv[k]
                bone_nodes.append(j)
            slots.append(bone_nodes.index(j))
        skin_slots[si] = slots
    if len(bone_nodes) > MAX_BONES:
        raise InputError(
            f"{path}: {len(bone_nodes)} bones, more than the stage's skinning shader "
            f"takes ({MAX_BONES})"
        )

    # Where a node sits in the bind pose (mesh space): a bone's own bind, else its
    # placement relative to the nearest bone.
    def node_bind(i: int) -> np.ndarray:
        if i in bind:
            return bind[i]
        a = parent[i]
        while a >= 0 and a not in bind:
            a = parent[a]
        ref = a if a >= 0 else bone_nodes[0]
        return bind[ref] @ np.linalg.inv(world[ref]) @ world[i]

    candidates = sorted(
        set(bone_nodes) | {i for i in range(len(g.nodes)) if g.nodes[i].mesh is None}
    )
    mapping_nodes, convention = _map_bones(g, candidates)
    missing_required = [n for n in REQUIRED if n not in mapping_nodes]
    if missing_required or not any(s in mapping_nodes for s in SPINE):
        lack = missing_required + ([] if any(s in mapping_nodes for s in SPINE) else ["a spine"])
        raise InputError(
            f"{path}: too few humanoid bones to dance: no {', '.join(lack)} "
            f"(bones are matched by Unreal, Mixamo, VRM, CMU or SMPL names, or a VRM "
            f"humanoid map; best match: {convention}, {len(mapping_nodes)} joints)"
        )
    mapped = {_J[n] for n in mapping_nodes}
    q = np.zeros((24, 3))
    for nm, node in mapping_nodes.items():
        q[_J[nm]] = node_bind(node)[:3, 3]
    # Facing, up and size from the skeleton.
    up = q[_J["head"]] - q[_J["pelvis"]]
    left = (q[_J["left_hip"]] - q[_J["right_hip"]]) + (
        q[_J["left_shoulder"]] - q[_J["right_shoulder"]]
    )
    if np.linalg.norm(up) < 1e-6 or np.linalg.norm(np.cross(up, left)) < 1e-9:
        raise InputError(f"{path}: the skeleton's hips, shoulders and head do not span a body")
    f = _frame(up, left)  # columns: up, left, forward (up x left = -forward)
    turn = np.stack([f[:, 1], f[:, 0], -f[:, 2]], axis=0)  # rows: left->x, up->y, fwd->z
    qt = q @ turn.T
    ankles = (qt[_J["left_ankle"], 1] + qt[_J["right_ankle"], 1]) / 2
    s_ankles = (SMPL_REST[_J["left_ankle"], 1] + SMPL_REST[_J["right_ankle"], 1]) / 2
    height = qt[_J["head"], 1] - ankles
    if not np.isfinite(height) or height < 1e-4:
        raise InputError(f"{path}: the skeleton's head is not above its ankles")
    scale = float((SMPL_REST[_J["head"], 1] - s_ankles) / height)
    # Then turned and placed where its trunk and legs are nearest SMPL's (least squares,
    # Kabsch; the arms left out, so an A-pose does not tilt the body).
    ids = [j for j in sorted(mapped) if j in _TRUNK_LEGS]
    a0, b0 = qt[ids] * scale, SMPL_REST[ids]
    u, _, vt = np.linalg.svd((a0 - a0.mean(0)).T @ (b0 - b0.mean(0)))
    fine = (u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt).T
    turn = fine @ turn
    qt = q @ turn.T
    shift = (b0 - qt[ids] * scale).mean(0)
    qa = qt * scale + shift  # the avatar's joints, turned, scaled and placed
    corr = rest_corrections(qa, mapped)
    # Each mapped joint's region turns about the avatar's joint and lands on SMPL's, but
    # where rigs put a joint elsewhere (the pelvis between or above the hips, the collar
    # in front of the chest or at the neck) the region instead lands so that the joints
    # after it do: the pelvis where the hips and spine start, the collar where the arm.
    move = SMPL_REST - np.einsum("jab,jb->ja", corr, qa)
    kids = [c for c in (_J["left_hip"], _J["right_hip"], _J["spine1"]) if c in mapped]
    move[0] = np.mean([SMPL_REST[c] - corr[0] @ qa[c] for c in kids], axis=0)
    for col, arm in (("left_collar", "left_shoulder"), ("right_collar", "right_shoulder")):
        if _J[col] in mapped:
            c, a = _J[col], _J[arm]
            corr[c] = corr[SMPL_PARENTS[c]]
            move[c] = SMPL_REST[a] - corr[c] @ qa[a]
    # Which SMPL joint each bone follows: its own, or its nearest mapped ancestor's.
    node_joint = {node: _J[nm] for nm, node in mapping_nodes.items()}
    bone_joint = np.zeros(len(bone_nodes), np.int32)
    for b, node in enumerate(bone_nodes):
        a = node
        while a >= 0 and a not in node_joint:
            a = parent[a]
        bone_joint[b] = node_joint.get(a, 0)
    # Per bone: rotation and translation putting its bind onto SMPL's rest.
    r_bone = corr[bone_joint]  # (B, 3, 3); a follower moves with the joint it follows
    t_bone = move[bone_joint]
    # -- the mesh --
    pos_l, nrm_l, jnt_l, wgt_l, shade_l, idx_l = [], [], [], [], [], []
    n_vert = 0
    first_skin: int | None = None
    for node_i, node in skinned:
        try:
            mesh = g.meshes[node.mesh]
            skin = g.skins[node.skin]
        except (IndexError, TypeError):
            raise InputError(
                f"{path}: node {node_i} names a mesh or skin that does not exist"
            ) from None
        si = node.skin
        slot_of = np.asarray(skin_slots[si], np.int64)
        # Another skin's mesh space, brought into the first skin's through a shared bone.
        to_first = np.eye(4)
        if first_skin is None:
            first_skin = si
        elif si != first_skin and skin.inverseBindMatrices is not None:
            ibm = reader.accessor(skin.inverseBindMatrices, "inverse bind matrices")
            m0 = ibm[0].astype(np.float64).reshape(4, 4).T
            to_first = bind[skin.joints[0]] @ m0
        for pk, prim in enumerate(mesh.primitives):
            if prim.mode not in (None, 4):
                continue  # points and lines are not drawn
            at = prim.attributes
            what = f"mesh {node.mesh} primitive {pk}"
            if at.POSITION is None or at.JOINTS_0 is None or at.WEIGHTS_0 is None:
                continue
            pos = reader.accessor(at.POSITION, what + " POSITION").astype(np.float64)
            n = len(pos)
            n_vert += n
            if n_vert > MAX_VERTICES:
                raise InputError(
                    f"{path}: more than {MAX_VERTICES} vertices ({n_vert} so far): too big a "
                    "mesh to draw every frame; decimate it (e.g. Blender's Decimate) first"
                )
            jnt = reader.accessor(at.JOINTS_0, what + " JOINTS_0").astype(np.int64)
            wgt = reader.accessor(at.WEIGHTS_0, what + " WEIGHTS_0").astype(np.float64)
            if pos.shape[1] != 3 or jnt.shape != (n, 4) or wgt.shape != (n, 4):
                raise InputError(f"{path}: {what}: attributes of different lengths")
            if jnt.max(initial=0) >= len(slot_of) or jnt.min(initial=0) < 0:
                raise InputError(f"{path}: {what}: a vertex names a joint the skin lacks")
            nrm = (
                reader.accessor(at.NORMAL, what + " NORMAL").astype(np.float64)
                if at.NORMAL is not None
                else None
            )
            uv = (
                reader.accessor(at.TEXCOORD_0, what + " TEXCOORD_0")
                if at.TEXCOORD_0 is not None
                else None
            )
            if prim.indices is not None:
                idx = reader.accessor(prim.indices, what + " indices").reshape(-1).astype(np.int64)
            else:
                idx = np.arange(n)
            if idx.size % 3 or (idx.size and (idx.max() >= n or idx.min() < 0)):
                raise InputError(f"{path}: {what}: triangle indices out of range")
            pos = pos @ to_first[:3, :3].T + to_first[:3, 3]
            if nrm is None or nrm.shape != (n, 3):
                nrm = _vertex_normals(pos, idx.reshape(-1, 3))
            else:
                nrm = nrm @ to_first[:3, :3].T
            pos_l.append(pos)
            nrm_l.append(nrm)
            jnt_l.append(slot_of[jnt])
            wgt_l.append(wgt)
            shade_l.append(_material_shade(reader, prim, uv, n))
            idx_l.append(idx.reshape(-1, 3) + sum(len(p) for p in pos_l[:-1]))
    if not pos_l:
        raise InputError(f"{path}: has no skinned triangles (JOINTS_0/WEIGHTS_0 on a mesh)")
    pos = np.concatenate(pos_l)
    nrm = np.concatenate(nrm_l)
    jnt = np.concatenate(jnt_l)
    wgt = np.concatenate(wgt_l)
    idx = np.concatenate(idx_l)
    if len(idx) > MAX_TRIANGLES:
        raise InputError(
            f"{path}: {len(idx)} triangles, more than the stage draws ({MAX_TRIANGLES}); "
            "decimate the mesh first"
        )
    tot = wgt.sum(1, keepdims=True)
    wgt = np.where(tot > 1e-8, wgt / np.maximum(tot, 1e-8), np.array([1.0, 0, 0, 0]))
    # Turned, scaled, placed: the file's bind pose in the stage's frame.
    src = (pos @ turn.T) * scale + shift
    nrm_t = nrm @ turn.T
    # Per-bone corrections, blended (linear blend skinning, once).
    r_v = np.einsum("nk,nkij->nij", wgt, r_bone[jnt])
    t_v = np.einsum("nk,nki->ni", wgt, t_bone[jnt])
    verts = np.einsum("nij,nj->ni", r_v, src) + t_v
    nrm_v = np.einsum("nij,nj->ni", r_v, nrm_t)
    nrm_v /= np.maximum(np.linalg.norm(nrm_v, axis=1, keepdims=True), 1e-9)
    # Feet on the floor: the soles are brought to ANKLE_HEIGHT below the ankles by
    # pressing what lies below the toe joints (the heel pad and the sole), so the toes
    # still hold their joints.
    notes: list[str] = []
    sole = float(verts[:, 1].min())
    level = min(s_ankles, (SMPL_REST[_J["left_foot"], 1] + SMPL_REST[_J["right_foot"], 1]) / 2)
    target = s_ankles - ANKLE_HEIGHT
    if sole < level - 1e-3 and target < level:
        k = (level - target) / (level - sole)
        below = verts[:, 1] < level
        verts[below, 1] = level - (level - verts[below, 1]) * k
        if abs(sole - target) > 0.005:
            notes.append(
                f"feet: soles {(s_ankles - sole) * 100:.1f} cm below the ankles, "
                f"brought to {ANKLE_HEIGHT * 100:.1f}"
            )
    return Avatar(
        name=name,
        path=path,
        vertices=verts.astype(np.float32),
        normals=nrm_v.astype(np.float32),
        joints=jnt.astype(np.float32),
        weights=wgt.astype(np.float32),
        shade=np.concatenate(shade_l).astype(np.float32),
        indices=idx.astype(np.uint32),
        bone_names=[g.nodes[i].name or f"node{i}" for i in bone_nodes],
        bone_joint=bone_joint,
        mapping={nm: g.nodes[node].name or f"node{node}" for nm, node in mapping_nodes.items()},
        convention=convention,
        scale=scale,
        source_vertices=src.astype(np.float32),
        notes=notes,
        closed=_is_closed(src, idx),
    )


def _is_closed(pos: np.ndarray, tri: np.ndarray) -> bool:
    """Whether the triangles (vertices welded by position, 10 um) close a surface: at most
    0.2 % of the edges on a border or shared the wrong way (a nostril, an eye socket)."""
    q = np.round(pos / 1e-5).astype(np.int64)
    _, weld = np.unique(q, axis=0, return_inverse=True)
    t = weld.reshape(-1)[tri.astype(np.int64)]
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    _, n_und = np.unique(np.sort(e, axis=1), axis=0, return_counts=True)
    _, n_dir = np.unique(e, axis=0, return_counts=True)
    bad = int((n_und != 2).sum()) + int((n_dir > 1).sum())
    return bad <= 0.002 * len(n_und)


def _vertex_normals(pos: np.ndarray, tri: np.ndarray) -> np.ndarray:
    fn = np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]])
    out = np.zeros_like(pos)
    for k in range(3):
        np.add.at(out, tri[:, k], fn)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)


def simplified(avatar: Avatar, cell: float = FAR_CELL) -> Avatar:
    """`avatar` with fewer triangles, for drawing small: vertex clustering in the bind pose
    (the vertices in each `cell`-sized cube become one, at their mean, with the skin
    weights and shade of the one nearest it and their mean normal); triangles that
    collapse are dropped, and one left facing against its vertices' normals (a fold) is
    turned over, so back faces can still be culled."""
    v = avatar.vertices.astype(np.float64)
    _, cl, counts = np.unique(
        np.floor(v / cell).astype(np.int64), axis=0, return_inverse=True, return_counts=True
    )
    cl = cl.reshape(-1)
    k = len(counts)
    mean = np.zeros((k, 3))
    np.add.at(mean, cl, v)
    mean /= counts[:, None]
    d = np.linalg.norm(v - mean[cl], axis=1)
    order = np.lexsort((d, cl))  # by cluster, nearest its mean first
    first = np.ones(len(order), bool)
    first[1:] = cl[order][1:] != cl[order][:-1]
    rep = order[first]  # each cluster's representative, in cluster order
    nrm = np.zeros((k, 3))
    np.add.at(nrm, cl, avatar.normals.astype(np.float64))
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where(length > 1e-6, nrm / np.maximum(length, 1e-9), avatar.normals[rep])
    tri = cl[avatar.indices.astype(np.int64)]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    _, first_of = np.unique(np.sort(tri, axis=1), axis=0, return_index=True)
    tri = tri[np.sort(first_of)]
    face = np.cross(mean[tri[:, 1]] - mean[tri[:, 0]], mean[tri[:, 2]] - mean[tri[:, 0]])
    fold = np.einsum("ij,ij->i", face, nrm[tri].sum(axis=1)) < 0
    tri[fold] = tri[fold][:, ::-1]
    pos = mean.astype(np.float32)
    return dataclasses.replace(
        avatar,
        name=f"{avatar.name} (far)",
        vertices=pos,
        normals=nrm.astype(np.float32),
        joints=avatar.joints[rep],
        weights=avatar.weights[rep],
        shade=avatar.shade[rep],
        indices=tri.astype(np.uint32),
        source_vertices=pos,
        notes=[],
    )


# -- posing --
def world_rotations(quats: np.ndarray) -> np.ndarray:
    """(24, 3, 3) world rotations from local SMPL quaternions (24, 4) x y z w."""
    local = quaternion_to_matrix(np.asarray(quats, np.float64))
    out = np.empty((24, 3, 3))
    out[0] = local[0]
    for j in range(1, 24):
        out[j] = out[SMPL_PARENTS[j]] @ local[j]
    return out


# Each joint's bone direction (towards this child) for the positions-only solver.
_DIR_CHILD = [
    _J["spine1"], _J["left_knee"], _J["right_knee"], _J["spine2"], _J["left_ankle"],
    _J["right_ankle"], _J["spine3"], _J["left_foot"], _J["right_foot"], _J["neck"],
    -1, -1, _J["head"], _J["left_shoulder"], _J["right_shoulder"], -1,
    _J["left_elbow"], _J["right_elbow"], _J["left_wrist"], _J["right_wrist"],
    _J["left_hand"], _J["right_hand"], -1, -1,
]  # fmt: skip


def _between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, 3, 3) smallest rotations taking directions a (n, 3) onto b (n, 3)."""
    a = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    b = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-12)
    v = np.cross(a, b)
    c = np.einsum("ni,ni->n", a, b)
    k = np.zeros((len(a), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    # Rodrigues: I + K + K^2 / (1 + c); an opposite pair (c -> -1) keeps the identity.
    f = np.where(c > -1 + 1e-6, 1.0 / np.maximum(1.0 + c, 1e-6), 0.0)
    return np.eye(3) + k + (k @ k) * f[:, None, None]


def _depth(j: int) -> int:
    return 0 if j == 0 else 1 + _depth(SMPL_PARENTS[j])


_LEVELS = [
    np.array([j for j in range(24) if _depth(j) == d])
    for d in range(1, 1 + max(_depth(j) for j in range(24)))
]
_CHILD = np.array([c if c >= 0 else j for j, c in enumerate(_DIR_CHILD)])
_HAS_CHILD = np.array([c >= 0 for c in _DIR_CHILD])
_PAR = np.array([max(p, 0) for p in SMPL_PARENTS])


def world_rotations_from_positions(p: np.ndarray) -> np.ndarray:
    """(24, 3, 3) world rotations that put SMPL's rest bones along the bones of joint
    positions `p` (24, 3), for a pose given without rotations: the pelvis and chest from
    two directions each, every other bone by the smallest turn from its parent's
    (no twist about a limb can be seen in positions). Vectorised by tree depth."""
    p = np.asarray(p, np.float64)
    s = SMPL_REST
    out = np.empty((24, 3, 3))
    out[0] = _two_axis(p, 0, np.eye(3))
    for lv in _LEVELS:
        base = out[_PAR[lv]]
        rest_d = np.einsum("nab,nb->na", base, s[_CHILD[lv]] - s[lv])
        now_d = p[_CHILD[lv]] - p[lv]
        ok = _HAS_CHILD[lv] & (np.linalg.norm(now_d, axis=1) > 1e-9)
        r = _between(np.where(ok[:, None], rest_d, 1.0), np.where(ok[:, None], now_d, 1.0))
        out[lv] = r @ base
        if _J["spine3"] in lv:
            k = int(np.flatnonzero(lv == _J["spine3"])[0])
            out[lv[k]] = _two_axis(p, _J["spine3"], out[lv[k]])
    return out


def _two_axis(p: np.ndarray, j: int, fallback: np.ndarray) -> np.ndarray:
    s = SMPL_REST
    m, left, right = (
        (_J["spine1"], _J["left_hip"], _J["right_hip"])
        if j == 0
        else (_J["neck"], _J["left_collar"], _J["right_collar"])
    )
    a, b = p[m] - p[j], p[left] - p[right]
    if np.linalg.norm(np.cross(a, b)) < 1e-9:
        return fallback
    return _frame(a, b) @ _frame(s[m] - s[j], s[left] - s[right]).T


def world_rotations_many(quats: np.ndarray) -> np.ndarray:
    """(n, 24, 3, 3) world_rotations of n dancers at once (quats (n, 24, 4)), one matrix
    product a level of the joint tree for all of them."""
    local = quaternion_to_matrix(np.asarray(quats, np.float64))
    out = np.empty_like(local)
    out[:, 0] = local[:, 0]
    for lv in _LEVELS:
        out[:, lv] = out[:, _PAR[lv]] @ local[:, lv]
    return out


def joint_matrices_many(positions: np.ndarray, world: np.ndarray) -> np.ndarray:
    """(n, 24, 4, 4) joint_matrices of n dancers: positions (n, 24, 3), world (n, 24, 3, 3)."""
    m = np.zeros((*world.shape[:2], 4, 4))
    m[..., :3, :3] = world
    m[..., :3, 3] = np.asarray(positions, np.float64) - np.einsum("njab,jb->nja", world, SMPL_REST)
    m[..., 3, 3] = 1.0
    return m


def joint_matrices(positions: np.ndarray, world: np.ndarray) -> np.ndarray:
    """(24, 4, 4): SMPL joint j's skin matrix [G_j | p_j - G_j s_j] (rest -> pose)."""
    m = np.zeros((24, 4, 4))
    m[:, :3, :3] = world
    m[:, :3, 3] = np.asarray(positions, np.float64) - np.einsum("jab,jb->ja", world, SMPL_REST)
    m[:, 3, 3] = 1.0
    return m


def skin_vertices(avatar: Avatar, bones: np.ndarray) -> np.ndarray:
    """The mesh posed on the CPU (what the vertex shader does): `bones` (B, 4, 4)."""
    w = avatar.weights.astype(np.float64)
    j = avatar.joints.astype(np.int64)
    m = np.einsum("nk,nkij->nij", w, bones[j])
    v = avatar.vertices.astype(np.float64)
    return np.einsum("nij,nj->ni", m[:, :3, :3], v) + m[:, :3, 3]


def avatar_info(avatar: Avatar) -> dict:
    """`livedance info --json AVATAR`."""
    return {
        "path": str(avatar.path),
        "kind": "avatar",
        "vertices": len(avatar.vertices),
        "triangles": avatar.triangles,
        "bones": avatar.bone_names,
        "mapped_by": avatar.convention,
        "mapping": avatar.mapping,
        "follows": {
            b: SMPL_JOINT_NAMES[j]
            for b, j in zip(avatar.bone_names, avatar.bone_joint, strict=True)
        },
        "lacks": avatar.missing,
        "scale": round(avatar.scale, 4),
        "notes": avatar.notes,
    }


def describe(avatar: Avatar) -> str:
    """What `livedance info AVATAR` prints."""
    lines = [
        f"{avatar.path}: avatar, {len(avatar.vertices)} vertices, {avatar.triangles} "
        f"triangles, {len(avatar.bone_names)} bones, mapped by {avatar.convention}, "
        f"scale {avatar.scale:.3f}",
        "  SMPL joint       bone",
    ]
    for n in SMPL_JOINT_NAMES:
        lines.append(f"  {n:16s} {avatar.mapping.get(n, '- (follows its parent)')}")
    followers = [
        f"{b} -> {SMPL_JOINT_NAMES[j]}"
        for b, j in zip(avatar.bone_names, avatar.bone_joint, strict=True)
        if avatar.mapping.get(SMPL_JOINT_NAMES[j]) != b
    ]
    if followers:
        lines.append(f"  unmapped bones follow: {', '.join(followers)}")
    miss = avatar.missing
    lines.append(f"  lacks: {', '.join(miss) if miss else 'none (every SMPL joint has a bone)'}")
    lines += [f"  note: {n}" for n in avatar.notes]
    return "\n".join(lines)
