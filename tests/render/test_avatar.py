"""The skinned avatar on a real EGL context (Mesa): both shipped mannequins and VRM files
built here with pygltflib load and map every SMPL joint; a file facing -z or bound in an
A-pose is aligned onto the same rest; a rendered T-pose covers the bind mesh; at real
CMU poses the avatar's silhouette overlaps the capsule figure's and its wrists, ankles
and head (skinned by the shader itself, read back by transform feedback) lie within 3 cm
of FK's joints; bad files are refused (exit 3 naming the file, or live: the current
avatar stays and the reason is logged once)."""

from __future__ import annotations

import logging
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from PIL import Image, ImageDraw

from livedance.control.params import ShowControl
from livedance.errors import InputError
from livedance.motion.bvh import read_bvh
from livedance.motion.retarget import retarget_bvh
from livedance.motion.rotations import matrix_to_quaternion, quaternion_to_matrix
from livedance.motion.skeleton import SMPL_JOINT_NAMES
from livedance.render import avatar as av
from livedance.render.gltf_file import GltfFile
from livedance.render.offscreen import OffscreenStage, egl_context
from livedance.render.shaders import SHADER_DIR, expand_includes
from livedance.render.stage import StageFrame, StageSettings
from livedance.render.themes import THEMES

W, H = 480, 360
J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
MALE = av.DATA_DIR / "human-male.glb"


@pytest.fixture(scope="module")
def cmu_poses(cmu_bvh_files):
    """Three real poses of CMU subject 05 (modern dance), retargeted onto SMPL: joint
    positions (3, 24, 3) and local quaternions (3, 24, 4)."""
    bvh = read_bvh(cmu_bvh_files[1])  # 05_02
    m = retarget_bvh(bvh, fps=30)
    frames = [40, 140, 240]
    return m.joints()[frames].astype(np.float32), matrix_to_quaternion(m.rotations[frames])


@pytest.fixture
def dark_floor(monkeypatch):
    """A theme whose floor grid is black, so the figure is the only light."""
    monkeypatch.setitem(THEMES, "test", {**THEMES["neon"], "grid": (0.0, 0.0, 0.0)})
    return "test"


def settle(off, frame, n=120):
    for _ in range(n):  # let the camera ease onto the dancer
        off.draw(frame, 1 / 30)
    return off.read()


def mask(img, level=12):
    return img.max(axis=2) > level


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def erode(m):
    """One pixel off a mask's edge (4-neighbourhood)."""
    out = m.copy()
    out[1:] &= m[:-1]
    out[:-1] &= m[1:]
    out[:, 1:] &= m[:, :-1]
    out[:, :-1] &= m[:, 1:]
    return out


def grow(m, n=1):
    out = m.copy()
    for _ in range(n):
        g = out.copy()
        g[1:] |= out[:-1]
        g[:-1] |= out[1:]
        g[:, 1:] |= out[:, :-1]
        g[:, :-1] |= out[:, 1:]
        out = g
    return out


def project(vp, pts):
    c = np.c_[pts, np.ones(len(pts))] @ vp.T
    ndc = c[:, :2] / c[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * W, (1 - ndc[:, 1]) / 2 * H]


def raster(vp, verts, tris):
    """The triangles' silhouette drawn on the CPU (PIL), no GPU involved."""
    px = project(vp, verts)
    img = Image.new("L", (W, H))
    d = ImageDraw.Draw(img)
    for t in tris:
        d.polygon([tuple(px[k]) for k in t], fill=255)
    return np.asarray(img) > 0


def rest_on_floor():
    p = av.SMPL_REST.copy()
    p[:, 1] -= p[:, 1].min() - 0.03  # the data's toes stand ~3 cm up
    return p.astype(np.float32)


IDENTITY = np.tile(np.array([0.0, 0.0, 0.0, 1.0], np.float32), (24, 1))


# -- building glTF files with the same reader library --
def _blob_views(g):
    return bytearray(g.binary_blob())


def _write_accessor(g, blob: bytearray, index: int, arr: np.ndarray) -> None:
    a = g.accessors[index]
    bv = g.bufferViews[a.bufferView]
    start = (bv.byteOffset or 0) + (a.byteOffset or 0)
    raw = np.ascontiguousarray(arr, np.float32).tobytes()
    assert bv.byteStride in (None, 0) and len(raw) <= bv.byteLength
    blob[start : start + len(raw)] = raw


def _read(g, index: int) -> np.ndarray:
    r = av._Reader.__new__(av._Reader)
    r.g, r.path = g, Path("built")
    r.file = GltfFile(r.path, g, [g.binary_blob()])
    return r.accessor(index, "test")


def built_vrm(
    tmp_path: Path,
    version: str,
    turn_y: float = 0.0,
    arms_down: float = 0.0,
    drop: tuple[str, ...] = (),
):
    """The male mannequin as a VRM: every node renamed (so only the humanoid map can
    tell the bones), the VRM 0.x or 1.0 humanoid extension added, optionally turned about
    y (a model facing -z) and its arms lowered (an A-pose bind), written as GLB."""
    g = pygltflib.GLTF2().load(str(MALE))
    names = [n.name for n in g.nodes]
    idx = {n: i for i, n in enumerate(names)}
    blob = _blob_views(g)
    skin = g.skins[0]
    prim = g.meshes[0].primitives[0]
    pos = _read(g, prim.attributes.POSITION).astype(np.float64)
    nrm = _read(g, prim.attributes.NORMAL).astype(np.float64)
    jnt = _read(g, prim.attributes.JOINTS_0).astype(int)
    wgt = _read(g, prim.attributes.WEIGHTS_0).astype(np.float64)
    ibm = _read(g, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    bind = np.linalg.inv(ibm)
    joints = list(skin.joints)
    if arms_down:
        # Bend each arm down about its shoulder in the bind pose (LBS of the mesh, and
        # every bind matrix of the arm's bones with it).
        parent = {c: i for i, n in enumerate(g.nodes) for c in (n.children or [])}
        tb = np.tile(np.eye(4), (len(joints), 1, 1))
        for side, sign in (("l", 1.0), ("r", -1.0)):
            top = idx[f"upperarm_{side}"]
            pivot = bind[joints.index(top)][:3, 3]
            c, s = np.cos(arms_down), np.sin(arms_down)
            rz = np.array([[c, sign * s, 0], [-sign * s, c, 0], [0, 0, 1.0]])
            m = np.eye(4)
            m[:3, :3], m[:3, 3] = rz, pivot - rz @ pivot
            for k, node in enumerate(joints):
                a = node
                while a in parent and a != top:
                    a = parent[a]
                if a == top:
                    tb[k] = m
        mv = np.einsum("nk,nkij->nij", wgt, tb[jnt])
        pos = np.einsum("nij,nj->ni", mv[:, :3, :3], pos) + mv[:, :3, 3]
        nrm = np.einsum("nij,nj->ni", mv[:, :3, :3], nrm)
        bind = tb @ bind
    if turn_y:
        c, s = np.cos(turn_y), np.sin(turn_y)
        r = np.eye(4)
        r[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
        pos = pos @ r[:3, :3].T
        nrm = nrm @ r[:3, :3].T
        bind = r @ bind
    _write_accessor(g, blob, prim.attributes.POSITION, pos)
    _write_accessor(g, blob, prim.attributes.NORMAL, nrm)
    _write_accessor(
        g, blob, skin.inverseBindMatrices, np.linalg.inv(bind).transpose(0, 2, 1).reshape(-1, 16)
    )
    g.set_binary_blob(bytes(blob))
    human = {v: av.UNREAL_BONES[k] for k, v in av.NAME_TABLES["vrm"].items() if k not in drop}
    for i, n in enumerate(g.nodes):
        n.name = f"bone{i}"
    vrm_name = {v: v[0].lower() + v[1:] for v in human}  # VRM spells them lowerCamel
    if version == "1.0":
        g.extensions = {
            "VRMC_vrm": {
                "specVersion": "1.0",
                "humanoid": {
                    "humanBones": {vrm_name[h]: {"node": idx[b]} for h, b in human.items()}
                },
            }
        }
        g.extensionsUsed = ["VRMC_vrm"]
    else:
        g.extensions = {
            "VRM": {
                "specVersion": "0.0",
                "humanoid": {
                    "humanBones": [{"bone": vrm_name[h], "node": idx[b]} for h, b in human.items()]
                },
            }
        }
        g.extensionsUsed = ["VRM"]
    out = tmp_path / f"built-{version}-{turn_y:.2f}-{arms_down:.2f}-{len(drop)}.vrm"
    g.save_binary(str(out))
    return out


# -- loading --
@pytest.mark.parametrize("name, triangles", [("mannequin", 13757), ("mannequin-female", 14244)])
def test_shipped_mannequins_load_with_every_smpl_joint(name, triangles):
    a = av.load_avatar(name)
    assert a.triangles == triangles and len(a.bone_names) == 66
    assert a.convention == "unreal" and a.missing == []
    assert a.closed  # a closed surface: the stage culls its back faces
    assert a.mapping["left_shoulder"] == "upperarm_l" and a.mapping["left_hand"] == "middle_01_l"
    np.testing.assert_allclose(a.weights.sum(1), 1.0, atol=1e-5)
    assert 0.95 < a.scale < 1.1  # 1.83 m tall, scaled to SMPL's ankle-to-head height
    # Aligned onto SMPL's rest: the figure spans SMPL's T-pose (hands at about +-0.8 m,
    # head top above the head joint, soles ANKLE_HEIGHT under the ankles).
    v = a.vertices
    assert v[:, 0].max() == pytest.approx(-v[:, 0].min(), abs=0.03)
    assert 0.8 < v[:, 0].max() < 1.0
    ankle = av.SMPL_REST[J["left_ankle"], 1]
    assert v[:, 1].min() == pytest.approx(ankle - av.ANKLE_HEIGHT, abs=0.005)
    assert v[:, 1].max() > av.SMPL_REST[J["head"], 1] + 0.15


@pytest.mark.parametrize("version", ["1.0", "0.x"])
def test_a_vrm_built_here_maps_by_its_humanoid_extension(tmp_path, version):
    path = built_vrm(tmp_path, version)
    a = av.load_avatar(path)
    assert a.convention == f"VRM {version} humanoid"
    # Every SMPL joint has its bone; the bones' own names are meaningless ("boneN").
    assert a.missing == [] and all(b.startswith("bone") for b in a.mapping.values())
    ref = av.load_avatar("mannequin")
    np.testing.assert_allclose(a.vertices, ref.vertices, atol=1e-4)


def test_a_model_facing_minus_z_and_an_a_pose_bind_are_aligned_onto_the_same_rest(tmp_path):
    ref = av.load_avatar("mannequin")
    turned = av.load_avatar(built_vrm(tmp_path, "1.0", turn_y=np.pi))
    np.testing.assert_allclose(turned.vertices, ref.vertices, atol=1e-3)
    a_pose = av.load_avatar(built_vrm(tmp_path, "1.0", arms_down=np.radians(40)))
    src = av.load_avatar(built_vrm(tmp_path, "1.0")).source_vertices
    # The file's own bind pose really is an A-pose: its hands hang 40 degrees down ...
    lw = ref.joints[:, 0] == ref.bone_names.index("hand_l")
    assert np.median(a_pose.source_vertices[lw, 1]) < np.median(src[lw, 1]) - 0.3
    # ... and aligned, the hands are back where the T-pose's are (within 2 cm).
    err = np.linalg.norm(a_pose.vertices[lw] - ref.vertices[lw], axis=1)
    assert np.median(err) < 0.02, np.median(err)


@pytest.mark.parametrize("buffers", ["data URI", ".bin file"])
def test_a_gltf_json_file_with_embedded_or_external_buffers_loads(tmp_path, buffers):
    g = pygltflib.GLTF2().load(str(MALE))
    if buffers == "data URI":
        g.convert_buffers(pygltflib.BufferFormat.DATAURI)
    else:
        (tmp_path / "mannequin.bin").write_bytes(g.binary_blob())
        g.buffers[0].uri = "mannequin.bin"
        g.set_binary_blob(b"")
    path = tmp_path / "mannequin.gltf"
    g.save_json(str(path))
    a = av.load_avatar(path)
    np.testing.assert_allclose(a.vertices, av.load_avatar("mannequin").vertices, atol=1e-6)


def test_joints_a_file_lacks_follow_their_parents(tmp_path, cmu_poses):
    """A humanoid map without an upper chest, neck, collars, toes or knuckles: it loads,
    says what it lacks, and those bones move with the joint above them."""
    lack = ("spine3", "neck", "left_collar", "right_collar", "left_foot", "right_hand")
    a = av.load_avatar(built_vrm(tmp_path, "1.0", drop=lack))
    assert sorted(a.missing) == sorted(lack)
    follows = dict(zip(a.bone_names, a.bone_joint, strict=True))
    # (bone names are the file's: boneN; find them by the male's own names)
    names = [n.name for n in pygltflib.GLTF2().load(str(MALE)).nodes]
    node = {n: f"bone{i}" for i, n in enumerate(names)}
    assert SMPL_JOINT_NAMES[follows[node["spine_03"]]] == "spine2"
    assert SMPL_JOINT_NAMES[follows[node["neck_01"]]] == "spine2"
    assert SMPL_JOINT_NAMES[follows[node["clavicle_l"]]] == "spine2"
    assert SMPL_JOINT_NAMES[follows[node["ball_l"]]] == "left_ankle"
    assert SMPL_JOINT_NAMES[follows[node["middle_01_r"]]] == "right_wrist"
    pos, quats = cmu_poses
    v = av.skin_vertices(a, av.joint_matrices(pos[0], av.world_rotations(quats[0]))[a.bone_joint])
    assert np.isfinite(v).all() and np.ptp(v[:, 1]) > 1.0


def test_livedance_info_lists_the_bones_their_mapping_and_what_is_lacking(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "livedance", "info", "mannequin-female"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "human-female.glb: avatar" in out and "66 bones" in out
    assert "left_elbow       lowerarm_l" in out and "lacks: none" in out
    assert "index_01_l -> left_wrist" in out


# -- the picture --
@pytest.mark.requires("egl")
def test_a_rendered_t_pose_matches_the_bind_pose(dark_floor):
    a = av.load_avatar("mannequin")
    off = OffscreenStage((W, H), StageSettings(theme=dark_floor, beat_accents=False))
    try:
        p = rest_on_floor()
        img = settle(off, StageFrame(p, IDENTITY))
        vp = off.stage.last_view_proj
        shown = mask(img)
        # The rest pose's bones take the bind mesh to where the dancer stands.
        offset = p[0] - av.SMPL_REST[0]
        bind = raster(vp, a.vertices + offset, a.indices)
        assert shown.sum() > 3000
        # PIL fills a polygon's outline pixels too, GL only pixels whose centres are in:
        # compare within that one pixel.
        inside = (shown & grow(bind, 0)).sum() / shown.sum()
        covered = (erode(bind) & shown).sum() / erode(bind).sum()
        assert inside > 0.99 and covered > 0.98, (inside, covered)
        # And the file's own bind pose (only turned and scaled) is much the same figure:
        # the corrections only move its joints onto SMPL's (hands ~5 cm in, hips closer).
        src = raster(vp, a.source_vertices + offset, a.indices)
        assert iou(shown, src) > 0.7, iou(shown, src)
    finally:
        off.release()


@pytest.mark.requires("egl")
@pytest.mark.parametrize("name", ["mannequin", "mannequin-female"])
def test_silhouette_overlaps_the_capsule_figure_at_real_cmu_poses(cmu_poses, dark_floor, name):
    pos, quats = cmu_poses
    figs = {}
    for look in ("capsules", name):
        off = OffscreenStage(
            (W, H), StageSettings(theme=dark_floor, beat_accents=False, avatar=look)
        )
        try:
            figs[look] = [mask(settle(off, StageFrame(pos[k], quats[k]))) for k in range(3)]
        finally:
            off.release()
    scores = [iou(c, m) for c, m in zip(figs["capsules"], figs[name], strict=True)]
    assert min(scores) >= 0.6, scores


def _feedback_program(ctx):
    """skin.glsl, the shader's own skinning, as a transform-feedback program."""
    path = SHADER_DIR / "skin_feedback.glsl"
    text = (
        '#include "skin.glsl"\nin vec3 in_pos;\nin vec4 in_joints;\nin vec4 in_weights;\n'
        "out vec3 out_pos;\nvoid main() {\n"
        "    out_pos = (skin_matrix(in_joints, in_weights) * vec4(in_pos, 1.0)).xyz;\n}\n"
    )
    src, _ = expand_includes(text, path)
    return ctx.program(vertex_shader="#version 330 core\n" + src, varyings=["out_pos"])


def joint_regressor(verts: np.ndarray, joint: np.ndarray, radius: float):
    """A joint as a blend of the mesh around it (as SMPL's joint regressor is): of the
    rest vertices within `radius`, non-negative weights summing to 1 whose blend is the
    rest joint (nearest uniform, by non-negative least squares). Skinned, the blend is
    where the mesh carries the joint."""
    from scipy.optimize import nnls

    idx = np.flatnonzero(np.linalg.norm(verts - joint, axis=1) < radius)
    k = len(idx)
    a = np.vstack([verts[idx].T.astype(np.float64) * 10.0, np.ones(k) * 10.0, np.eye(k) * 0.01])
    b = np.r_[joint * 10.0, 10.0, np.full(k, 0.01 / k)]
    w, _ = nnls(a, b)
    assert k > 20 and np.linalg.norm(w @ verts[idx] - joint) < 0.005, (k, joint)
    return idx, w


# The mesh around each joint checked: within a limb's radius or so.
REGRESSED = {
    "left_wrist": 0.04,
    "right_wrist": 0.04,
    "left_ankle": 0.06,
    "right_ankle": 0.06,
    "head": 0.09,
}


@pytest.mark.requires("egl")
@pytest.mark.parametrize("name", ["mannequin", "mannequin-female"])
def test_skinned_wrists_ankles_and_head_lie_within_3_cm_of_fk_joints(cmu_poses, name):
    pos, quats = cmu_poses
    a = av.load_avatar(name)
    ctx = egl_context()
    try:
        prog = _feedback_program(ctx)
        fbo = ctx.simple_framebuffer((4, 4))  # llvmpipe writes no feedback without one
        fbo.use()
        data = np.concatenate([a.vertices, a.joints, a.weights], axis=1).astype("f4")
        vbo = ctx.buffer(data.tobytes())
        out = ctx.buffer(reserve=len(a.vertices) * 12)
        vao = ctx.vertex_array(prog, [(vbo, "3f 4f 4f", "in_pos", "in_joints", "in_weights")])
        regressors = {
            j: joint_regressor(a.vertices, av.SMPL_REST[J[j]], r) for j, r in REGRESSED.items()
        }
        for k in range(3):
            world = av.world_rotations(quats[k])
            bones = np.zeros((av.MAX_BONES, 4, 4), np.float32)
            bones[: len(a.bone_names)] = av.joint_matrices(pos[k], world)[a.bone_joint]
            prog["u_bones"].write(bones.transpose(0, 2, 1).tobytes())
            vao.transform(out)
            skinned = np.frombuffer(out.read(), np.float32).reshape(-1, 3)
            bones64 = av.joint_matrices(pos[k], world)[a.bone_joint]
            np.testing.assert_allclose(skinned, av.skin_vertices(a, bones64), atol=1e-4)
            for joint, (idx, w) in regressors.items():
                err = np.linalg.norm(w @ skinned[idx] - pos[k][J[joint]])
                assert err < 0.03, (name, k, joint, err)
        for obj in (vao, vbo, out, fbo):
            obj.release()
    finally:
        ctx.release()


@pytest.mark.requires("egl")
def test_the_avatar_is_drawn_without_the_interpreter_lock_and_the_same(cmu_poses):
    """The avatar's draw call goes through ctypes (the lock released while llvmpipe
    shades and bins it, so the engine's threads run): the picture is moderngl's own."""
    pos, quats = cmu_poses
    off = OffscreenStage((W, H), StageSettings(beat_accents=False))
    try:
        assert off.stage._unlocked.ok
        frame = StageFrame(pos[1], quats[1])
        a = settle(off, frame, 30)
        off.stage._unlocked.ok = False
        b = off.render(frame, 1 / 30)
        assert mask(a).sum() > 2000 and np.array_equal(a, b)
    finally:
        off.release()


def test_quaternions_and_positions_pose_the_avatar_alike(cmu_poses):
    """A pose without rotations (a replayed take) is posed from its positions: no twist
    about the limbs, but every bone points the same way, so the mesh is close."""
    pos, quats = cmu_poses
    a = av.load_avatar("mannequin")
    for k in range(3):
        w_q = av.world_rotations(quats[k])
        w_p = av.world_rotations_from_positions(pos[k])
        np.testing.assert_allclose(
            w_p @ w_p.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (24, 3, 3)), atol=1e-6
        )
        vq = av.skin_vertices(a, av.joint_matrices(pos[k], w_q)[a.bone_joint])
        vp = av.skin_vertices(a, av.joint_matrices(pos[k], w_p)[a.bone_joint])
        assert np.median(np.linalg.norm(vq - vp, axis=1)) < 0.04
    np.testing.assert_allclose(quaternion_to_matrix(IDENTITY), av.world_rotations(IDENTITY))


# -- bad input --
def _triangle_gltf(path: Path, skinned: bool, n_joints: int = 1, n_vertices: int = 3) -> Path:
    """A minimal glTF (GLB): one triangle fan of `n_vertices`, skinned to a chain of
    `n_joints` bones named bone0.. when `skinned`."""
    pos = np.zeros((n_vertices, 3), np.float32)
    pos[:, 0] = np.arange(n_vertices) % 3
    pos[:, 1] = np.arange(n_vertices) // 3 * 1e-3
    idx = np.arange(n_vertices - n_vertices % 3, dtype=np.uint32)
    parts = [pos.tobytes(), idx.tobytes()]
    accessors = [
        pygltflib.Accessor(bufferView=0, componentType=5126, count=n_vertices, type="VEC3"),
        pygltflib.Accessor(bufferView=1, componentType=5125, count=len(idx), type="SCALAR"),
    ]
    attrs = pygltflib.Attributes(POSITION=0)
    nodes = [pygltflib.Node(mesh=0)]
    skins = []
    if skinned:
        joints = np.zeros((n_vertices, 4), np.uint8)
        weights = np.tile(np.array([1, 0, 0, 0], np.float32), (n_vertices, 1))
        ibm = np.tile(np.eye(4, dtype=np.float32).reshape(1, 16), (n_joints, 1))
        parts += [joints.tobytes(), weights.tobytes(), ibm.tobytes()]
        accessors += [
            pygltflib.Accessor(bufferView=2, componentType=5121, count=n_vertices, type="VEC4"),
            pygltflib.Accessor(bufferView=3, componentType=5126, count=n_vertices, type="VEC4"),
            pygltflib.Accessor(bufferView=4, componentType=5126, count=n_joints, type="MAT4"),
        ]
        attrs = pygltflib.Attributes(POSITION=0, JOINTS_0=2, WEIGHTS_0=3)
        nodes = [pygltflib.Node(mesh=0, skin=0)] + [
            pygltflib.Node(name=f"bone{i}", children=[i + 2] if i + 1 < n_joints else [])
            for i in range(n_joints)
        ]
        skins = [pygltflib.Skin(joints=list(range(1, n_joints + 1)), inverseBindMatrices=4)]
    views, off = [], 0
    for p in parts:
        views.append(pygltflib.BufferView(buffer=0, byteOffset=off, byteLength=len(p)))
        off += len(p)
    g = pygltflib.GLTF2(
        scene=0,
        scenes=[pygltflib.Scene(nodes=[0] + ([1] if skinned else []))],
        nodes=nodes,
        meshes=[pygltflib.Mesh(primitives=[pygltflib.Primitive(attributes=attrs, indices=1)])],
        skins=skins,
        accessors=accessors,
        bufferViews=views,
        buffers=[pygltflib.Buffer(byteLength=off)],
    )
    g.set_binary_blob(b"".join(parts))
    g.save_binary(str(path))
    return path


def _huge(tmp_path: Path) -> Path:
    """The mannequin with a second skinned primitive of 250,000 vertices."""
    g = pygltflib.GLTF2().load(str(MALE))
    blob = bytearray(g.binary_blob())
    n = 250_000
    new = [np.zeros((n, 3), np.float32), np.zeros((n, 4), np.uint8), np.zeros((n, 4), np.float32)]
    new[2][:, 0] = 1.0
    first = len(g.accessors)
    for arr, (ctype, typ) in zip(
        new, ((5126, "VEC3"), (5121, "VEC4"), (5126, "VEC4")), strict=True
    ):
        g.bufferViews.append(
            pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=arr.nbytes)
        )
        g.accessors.append(
            pygltflib.Accessor(
                bufferView=len(g.bufferViews) - 1, componentType=ctype, count=n, type=typ
            )
        )
        blob += arr.tobytes()
    g.buffers[0].byteLength = len(blob)
    g.meshes[0].primitives.append(
        pygltflib.Primitive(
            attributes=pygltflib.Attributes(POSITION=first, JOINTS_0=first + 1, WEIGHTS_0=first + 2)
        )
    )
    g.set_binary_blob(bytes(blob))
    path = tmp_path / "huge.glb"
    g.save_binary(str(path))
    return path


def _unnamed(tmp_path: Path) -> Path:
    g = pygltflib.GLTF2().load(str(MALE))
    for i, node in enumerate(g.nodes):
        node.name = f"bone{i}" if node.name not in ("pelvis", "thigh_l", "calf_l") else node.name
    path = tmp_path / "few.glb"
    g.save_binary(str(path))
    return path


def _cyclic(tmp_path: Path) -> Path:
    g = pygltflib.GLTF2().load(str(MALE))
    g.nodes[1].children = [*(g.nodes[1].children or []), len(g.nodes) - 1]  # root under head
    path = tmp_path / "loop.glb"
    g.save_binary(str(path))
    return path


def test_bad_files_are_refused_with_the_file_and_the_reason(tmp_path):
    text = tmp_path / "notes.glb"
    text.write_text("this is not a model\n")
    cases = {
        text: "not a glTF file",
        _triangle_gltf(tmp_path / "static.glb", skinned=False): "has no skin",
        _triangle_gltf(tmp_path / "bones.glb", True, n_joints=av.MAX_BONES + 1): (
            f"{av.MAX_BONES + 1} bones, more than the stage's skinning shader takes"
        ),
        _unnamed(tmp_path): "too few humanoid bones to dance: no right_hip",
        _huge(tmp_path): "too big a mesh",
        _cyclic(tmp_path): "the node hierarchy has a cycle",
    }
    for path, why in cases.items():
        with pytest.raises(InputError, match=str(path)) as exc:
            av.load_avatar(path)
        assert why in str(exc.value), str(exc.value)
    r = subprocess.run(
        [sys.executable, "-m", "livedance", "info", str(tmp_path / "few.glb")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 3 and "few.glb: too few humanoid bones" in r.stderr


@pytest.mark.requires("egl")
def test_live_a_bad_avatar_keeps_the_current_one_and_says_why_once(tmp_path, caplog):
    bad = tmp_path / "broken.vrm"
    bad.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    off = OffscreenStage((160, 120), StageSettings(beat_accents=False))
    show = ShowControl(object(), off.stage.settings)
    try:
        assert off.stage.avatar_spec == "mannequin"
        with pytest.raises(ValueError, match="avatar"):
            show.set("avatar", "giraffe")  # neither a built-in nor a model file
        caplog.set_level(logging.WARNING)
        show.set("avatar", str(bad))
        p = rest_on_floor()
        for _ in range(50):
            off.render(StageFrame(p), 1 / 30)
            time.sleep(0.01)
        warned = [r for r in caplog.records if "broken.vrm" in r.getMessage()]
        assert len(warned) == 1 and "keeping mannequin" in warned[0].getMessage()
        assert off.stage.avatar_spec == "mannequin" and off.stage.settings.avatar == "mannequin"
        assert off.stage.avatar is not None
        # A good one is switched to (read on a worker thread, shown when ready).
        show.set("avatar", "mannequin-female")
        deadline = time.monotonic() + 20
        while off.stage.avatar_spec != "mannequin-female" and time.monotonic() < deadline:
            off.render(StageFrame(p), 1 / 30)
        assert off.stage.avatar is not None and off.stage.avatar.triangles == 14244
        show.action("next_avatar")  # the window's A key: on to the capsules
        off.render(StageFrame(p), 1 / 30)
        assert off.stage.avatar is None and off.stage.avatar_spec == "capsules"
    finally:
        off.release()


@pytest.mark.requires("liblo")
def test_osc_control_switches_the_avatar(tmp_path):
    """/livedance/ctl/avatar s NAME through the real control port (liblo's oscsend)."""
    from livedance.control.osc_in import ControlServer
    from livedance.engine.controls import Controls

    settings = StageSettings(beat_accents=False)
    srv = ControlServer(Controls(), 0, show=ShowControl(Controls(), settings)).start()
    try:
        for value in ("mannequin-female", "giraffe", str(tmp_path / "mine.vrm")):
            subprocess.run(
                ["oscsend", "localhost", str(srv.port), "/livedance/ctl/avatar", "s", value],
                check=True,
                timeout=10,
            )
        deadline = time.monotonic() + 10
        while srv.applied + srv.ignored < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        # A name or a model file's path is taken (the stage reads and judges the file);
        # anything else is ignored at the port.
        assert srv.applied == 2 and srv.ignored == 1
        assert settings.avatar == str(tmp_path / "mine.vrm")
    finally:
        srv.stop()


@pytest.mark.requires("egl")
def test_a_bad_avatar_in_the_config_is_exit_3_naming_the_file(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "livedance",
            "snapshot",
            "--avatar",
            str(tmp_path / "nowhere.glb"),
            "--out",
            str(tmp_path / "x.png"),
            str(
                Path(__file__).resolve().parents[1]
                / "data"
                / "shared"
                / "motion"
                / "cmu_salsa"
                / "60_01.bvh"
            ),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 3, r.stderr
    assert "nowhere.glb: no such avatar file" in r.stderr


def test_the_bone_limit_is_the_shaders():
    text = (SHADER_DIR / "skin.glsl").read_text()
    assert f"u_bones[{av.MAX_BONES}]" in text
