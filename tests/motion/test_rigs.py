"""Exports for avatars: `export-motion --skeleton mixamo|vrm` writes a BVH on the target
rig's names and hierarchy, in a T-pose rest, read back by an independent parser (bvhio),
whose forward kinematics lands where ours does on a real clip."""

import bvhio
import numpy as np
import pytest
from helpers import run_cli as run

from livedance.motion.files import load_motion, save_motion
from livedance.motion.rigs import MIXAMO_BONES, VRM_BONES, rig_skeleton
from livedance.motion.skeleton import SMPL_JOINT_NAMES, SMPL_PARENTS

END_EFFECTORS = ("left_wrist", "right_wrist", "left_foot", "right_foot", "head")


@pytest.fixture(scope="module")
def clip_npz(cmu_bvh_files, tmp_path_factory):
    m = load_motion(cmu_bvh_files[3])
    m = type(m)(m.rotations[:240], m.trans[:240], m.fps)  # 4 s of a real dance clip
    path = tmp_path_factory.mktemp("rig") / "clip.npz"
    save_motion(m, path)
    return path, m


@pytest.mark.parametrize("rig, table", [("mixamo", MIXAMO_BONES), ("vrm", VRM_BONES)])
def test_rig_bvh_names_hierarchy_tpose_and_fk(clip_npz, tmp_path, rig, table):
    npz, motion = clip_npz
    out = tmp_path / f"{rig}.bvh"
    proc = run("export-motion", npz, "--out", out, "--skeleton", rig)
    assert f"{rig} skeleton" in proc.stdout
    root = bvhio.readAsHierarchy(str(out))
    joints = {j.Name: j for j, _, _ in root.layout()}
    assert set(joints) == set(table.values())
    for k, name in enumerate(SMPL_JOINT_NAMES):  # the hierarchy is SMPL's, renamed
        if name in table and SMPL_PARENTS[k] >= 0:
            assert joints[table[name]].Parent.Name == table[SMPL_JOINT_NAMES[SMPL_PARENTS[k]]]
    # T-pose rest: arms level and straight out, legs straight down.
    rest = {n: np.array(list(j.PositionWorld)) / 100.0 for n, j in joints.items()}
    arm, hand = rest[table["left_shoulder"]], rest[table["left_wrist"]]
    assert abs(hand[1] - arm[1]) < 0.03 and hand[0] - arm[0] > 0.45
    hip, ankle = rest[table["left_hip"]], rest[table["left_ankle"]]
    assert hip[1] - ankle[1] > 0.7 and np.hypot(*(hip - ankle)[[0, 2]]) < 0.06
    # Posed: the parser's FK puts the end effectors where ours does (within 2 cm).
    ours = motion.joints()
    for f in (0, 120, 239):
        root.loadPose(f)
        for name in END_EFFECTORS:
            got = np.array(list(joints[table[name]].PositionWorld)) / 100.0
            assert np.linalg.norm(got - ours[f, SMPL_JOINT_NAMES.index(name)]) < 0.02


def test_rig_skeleton_keeps_smpl_rest_and_refuses_unknown_rigs():
    sk, kept = rig_skeleton("vrm")
    assert len(sk.names) == 22 and "left_hand" not in [SMPL_JOINT_NAMES[i] for i in kept]
    assert sk.names[0] == "Hips"
    proc = run("export-motion", "x.npz", "--out", "x.bvh", "--skeleton", "fbx", check=False)
    assert proc.returncode == 2 and "--skeleton" in proc.stderr


def test_a_rig_needs_a_bvh_output(clip_npz, tmp_path):
    proc = run(
        "export-motion",
        clip_npz[0],
        "--out",
        tmp_path / "x.csv",
        "--skeleton",
        "mixamo",
        check=False,
    )
    assert proc.returncode != 0 and "only BVH" in proc.stderr
    assert not (tmp_path / "x.csv").exists()
