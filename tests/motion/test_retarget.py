import numpy as np
import pytest

from livedance.errors import InputError
from livedance.motion.bvh import read_bvh
from livedance.motion.retarget import (
    CMU_MAP,
    LIMBS,
    detect_map,
    limb_targets,
    load_joint_map,
    retarget_bvh,
    skeleton_size,
)
from livedance.motion.skeleton import SMPL_JOINT_NAMES, SMPL_SKELETON


def _source_and_result(path):
    bvh = read_bvh(path)
    motion = retarget_bvh(bvh, fps=bvh.fps)  # same rate: frames line up one to one
    idx = [bvh.skeleton.names.index(CMU_MAP[n]) for n in SMPL_JOINT_NAMES]
    scale = skeleton_size(SMPL_SKELETON) / skeleton_size(bvh.skeleton, idx)
    src = bvh.forward_kinematics()[0][:, idx] * scale
    return bvh, motion, idx, scale, src


def test_cmu_map_detected_and_scale_sane(cmu_bvh_files):
    bvh = read_bvh(cmu_bvh_files[0])
    assert detect_map(bvh.skeleton) is CMU_MAP
    _, motion, _, scale, _ = _source_and_result(cmu_bvh_files[0])
    assert 0.03 < scale < 0.1  # CMU BVH units are about 5.6 cm
    assert 0.8 < np.median(motion.joints()[:, 0, 1]) < 1.1  # pelvis at standing height


@pytest.mark.parametrize("k", [1, 6, 11])
def test_retargeted_end_effectors_follow_source(cmu_bvh_files, k):
    bvh, motion, idx, scale, src = _source_and_result(cmu_bvh_files[k])
    joints = motion.joints()
    # Ankles land on the scaled source's ankles (feet planted where the dancer's were).
    ankles = np.linalg.norm(joints[:, [7, 8]] - src[:, [7, 8]], axis=-1)
    assert np.median(ankles) < 0.01 and ankles.max() < 0.05
    # Wrists: the source's shoulder-to-wrist reach, scaled to SMPL's arm, from SMPL's shoulder.
    targets = limb_targets(motion.rotations, motion.trans, src, bvh.skeleton, idx, scale)
    wrists = np.linalg.norm(joints[:, [20, 21]] - targets[:, :2, 0], axis=-1)
    assert np.median(wrists) < 0.01 and wrists.max() < 0.05
    # Elbows and knees bend the same way as the source's (same side of the limb line).
    for n, (a, b, c) in enumerate(LIMBS):
        ref = targets[:, n, 1] - joints[:, a]
        line = joints[:, c] - joints[:, a]
        bend = joints[:, b] - joints[:, a]
        line /= np.linalg.norm(line, axis=-1, keepdims=True)
        ref = ref - np.sum(ref * line, -1, keepdims=True) * line
        bend = bend - np.sum(bend * line, -1, keepdims=True) * line
        cos = np.sum(ref * bend, -1) / (
            np.linalg.norm(ref, axis=-1) * np.linalg.norm(bend, axis=-1) + 1e-9
        )
        bent = np.linalg.norm(bend, axis=-1) > 0.02
        assert np.mean(cos[bent] > 0.9) > 0.95


def test_retarget_bone_directions_of_torso_follow_source(cmu_bvh_files):
    _, motion, _, _, src = _source_and_result(cmu_bvh_files[2])
    j = motion.joints()
    # Pelvis -> neck direction (the spine's overall lean) follows the source.
    d_ours = j[:, 12] - j[:, 0]
    d_src = src[:, 12] - src[:, 0]
    cos = np.sum(d_ours * d_src, -1) / (
        np.linalg.norm(d_ours, axis=-1) * np.linalg.norm(d_src, axis=-1)
    )
    assert np.median(cos) > 0.95


def test_resampled_to_60fps_with_same_duration(cmu_bvh_files):
    bvh = read_bvh(cmu_bvh_files[4])
    motion = retarget_bvh(bvh, fps=60.0)
    assert motion.fps == 60.0
    assert abs(motion.duration - bvh.num_frames * bvh.frame_time) < 2 / 60


def test_unknown_joint_in_map_is_a_clear_error(cmu_bvh_files, tmp_path):
    bvh = read_bvh(cmu_bvh_files[0])
    bad = dict(CMU_MAP, left_wrist="LeftPaw")
    with pytest.raises(InputError, match="'left_wrist' to 'LeftPaw'.*does not have"):
        retarget_bvh(bvh, bad, where="x.bvh")
    with pytest.raises(InputError, match="'tail', which is not an SMPL joint"):
        retarget_bvh(bvh, dict(CMU_MAP, tail="Hips"))
    partial = dict(CMU_MAP)
    del partial["left_elbow"]  # a limb joint cannot be inferred
    with pytest.raises(InputError, match="no source joint for left_elbow"):
        retarget_bvh(bvh, partial)
    (tmp_path / "map.toml").write_text(
        "[joints]\n" + "\n".join(f'{k} = "{v}"' for k, v in CMU_MAP.items())
    )
    assert load_joint_map(tmp_path / "map.toml") == CMU_MAP
    (tmp_path / "bad.toml").write_text("[joints\n")
    with pytest.raises(InputError, match="bad.toml"):
        load_joint_map(tmp_path / "bad.toml")


def test_unmapped_skeleton_asks_for_a_map(tmp_path):
    f = tmp_path / "odd.bvh"
    f.write_text(
        "HIERARCHY\nROOT Body\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition "
        "Zposition\n\tEnd Site\n\t{\n\t\tOFFSET 0 1 0\n\t}\n}\nMOTION\nFrames: 1\n"
        "Frame Time: 0.1\n0 0 0\n"
    )
    with pytest.raises(InputError, match="--map"):
        retarget_bvh(read_bvh(f))


def test_example_map_file_is_the_builtin_cmu_map():
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "joint_map_cmu.toml"
    assert load_joint_map(example) == CMU_MAP


def test_partial_map_infers_joints_that_follow_their_parents(cmu_bvh_files):
    from livedance.motion.retarget import inferred_joints
    from livedance.motion.skeleton import SMPL_PARENTS

    bvh = read_bvh(cmu_bvh_files[3])
    partial = {
        k: v
        for k, v in CMU_MAP.items()
        if k not in ("spine2", "left_foot", "right_foot", "left_hand", "right_hand", "head")
    }
    assert inferred_joints(partial) == [
        "spine2",
        "left_foot",
        "right_foot",
        "head",
        "left_hand",
        "right_hand",
    ]
    full = retarget_bvh(bvh, CMU_MAP, fps=bvh.fps)
    part = retarget_bvh(bvh, partial, fps=bvh.fps)
    eye = np.eye(3)
    for name in inferred_joints(partial):
        j = SMPL_JOINT_NAMES.index(name)
        # No rotation of its own: the joint's world rotation is its parent's.
        assert np.allclose(part.rotations[:, j], eye, atol=1e-6), name
    # The spine still bends like the source's: spine3 follows the source's Spine1, and the
    # chest and neck end where the full map puts them (within a few cm).
    jp, jf = part.joints(), full.joints()
    for name in ("spine3", "neck", "left_wrist", "right_ankle"):
        j = SMPL_JOINT_NAMES.index(name)
        assert np.median(np.linalg.norm(jp[:, j] - jf[:, j], axis=-1)) < 0.05, name
    # An inferred child keeps its bone at rest relative to its parent.
    j = SMPL_JOINT_NAMES.index("left_foot")
    par = SMPL_PARENTS[j]
    bone = np.linalg.norm(jp[:, j] - jp[:, par], axis=-1)
    assert np.allclose(bone, bone[0], atol=1e-5)


def test_salsa_daz_skeleton_converts_with_the_builtin_map(shared_data):
    from livedance.motion.retarget import DAZ_MAP, inferred_joints

    f = shared_data / "motion" / "cmu_salsa" / "60_01.bvh"
    bvh = read_bvh(f)
    assert detect_map(bvh.skeleton) is DAZ_MAP
    assert set(inferred_joints(DAZ_MAP)) == {
        "spine2",
        "left_foot",
        "right_foot",
        "left_hand",
        "right_hand",
    }
    motion = retarget_bvh(bvh, fps=60.0)
    j = motion.joints()
    assert np.isfinite(j).all() and abs(motion.duration - bvh.num_frames / bvh.fps) < 0.05
    # Smaller than life in the file (hip ~0.67 m): scaled to SMPL's legs, feet on the floor.
    assert 0.8 < np.median(j[:, 0, 1]) < 1.0
    assert abs(np.median(j[:, [10, 11], 1].min(axis=1))) < 0.05
    # Both partners dance: the joints move like dance (0.3-3 m/s mean joint speed).
    speed = np.linalg.norm(np.diff(j, axis=0), axis=-1).mean() * 60
    assert 0.3 < speed < 3.0
