import numpy as np
import pytest

from livedance.motion.kinematics import forward_kinematics
from livedance.motion.motion import SmplMotion
from livedance.motion.rotations import axis_angle_to_matrix, euler_to_matrix
from livedance.motion.skeleton import (
    SMPL_JOINT_NAMES,
    SMPL_PARENTS,
    SMPL_SKELETON,
    Skeleton,
)
from livedance.motion.vector import MOTION_DIM, from_motion_vector, to_motion_vector

RNG = np.random.default_rng(3)


def random_motion(t: int = 40) -> SmplMotion:
    poses = RNG.normal(scale=0.4, size=(t, 24, 3))
    trans = np.cumsum(RNG.normal(scale=0.01, size=(t, 3)), axis=0) + [0, 0.9, 0]
    return SmplMotion.from_axis_angle(poses, trans, 60.0)


def test_smpl_skeleton_conventions():
    assert len(SMPL_JOINT_NAMES) == 24 and SMPL_JOINT_NAMES[0] == "pelvis"
    assert SMPL_JOINT_NAMES[SMPL_PARENTS[SMPL_JOINT_NAMES.index("left_knee")]] == "left_hip"
    rest = SMPL_SKELETON.rest_positions()
    name = SMPL_JOINT_NAMES.index
    assert rest[name("head")][1] > 0.5 > rest[name("left_ankle")][1] + 1.2  # y-up
    assert rest[name("left_wrist")][0] > 0.5 and rest[name("right_wrist")][0] < -0.5  # left = +x
    assert rest[name("left_foot")][2] > rest[name("left_ankle")][2]  # toes point +z (forward)
    height = rest[name("head")][1] - min(rest[name("left_foot")][1], rest[name("left_ankle")][1])
    assert 1.2 < height < 1.8  # metres


def test_fk_rest_pose_and_root_rotation():
    t = 3
    rots = np.broadcast_to(np.eye(3), (t, 24, 3, 3)).copy()
    trans = np.array([[0, 0, 0], [1.0, 2.0, 3.0], [0, 0, 0]])
    rots[2, 0] = euler_to_matrix(np.array([0, 90.0, 0]), "XYZ")
    pos, glob = forward_kinematics(rots, trans)
    rest = SMPL_SKELETON.rest_positions()
    assert np.allclose(pos[0], rest)
    assert np.allclose(pos[1], rest + trans[1])
    assert np.allclose(pos[2], rest @ rots[2, 0].T)  # the whole body turned about y
    assert np.allclose(glob[2], rots[2, 0])


def test_fk_keeps_bone_lengths_and_composes_rotations():
    m = random_motion()
    pos, glob = forward_kinematics(m.rotations, m.trans)
    parents = np.array(SMPL_PARENTS[1:])
    lengths = np.linalg.norm(pos[:, 1:] - pos[:, parents], axis=-1)
    assert np.allclose(lengths, SMPL_SKELETON.bone_lengths()[1:], atol=1e-12)
    k = SMPL_JOINT_NAMES.index("left_elbow")
    chain = np.eye(3)
    j = k
    path = []
    while j >= 0:
        path.append(j)
        j = SMPL_PARENTS[j]
    for j in reversed(path):
        chain = chain @ m.rotations[5, j]
    assert np.allclose(glob[5, k], chain)


def test_fk_shape_errors():
    with pytest.raises(ValueError, match="local_rotations"):
        forward_kinematics(np.zeros((2, 23, 3, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="root_translation"):
        forward_kinematics(np.zeros((2, 24, 3, 3)), np.zeros((3, 3)))


def test_skeleton_validation():
    with pytest.raises(ValueError, match="parent"):
        Skeleton(("a", "b"), (-1, 1), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="unique"):
        Skeleton(("a", "a"), (-1, 0), np.zeros((2, 3)))


def test_motion_vector_round_trip_and_projection():
    m = random_motion(10)
    vec = to_motion_vector(m.trans, m.rotations)
    assert vec.shape == (10, MOTION_DIM) == (10, 219)
    assert np.allclose(vec[:, :3], m.trans)
    assert np.allclose(vec[0, 3:12].reshape(3, 3), m.rotations[0, 0])  # row-major
    trans, rots = from_motion_vector(vec)
    assert np.allclose(rots, m.rotations) and np.allclose(trans, m.trans)
    noisy = vec + RNG.normal(scale=0.02, size=vec.shape)
    _, proj = from_motion_vector(noisy)
    assert np.allclose(np.linalg.det(proj), 1.0)
    with pytest.raises(ValueError, match="219"):
        from_motion_vector(np.zeros((4, 218)))


def test_resample_halves_frames_and_interpolates():
    m = random_motion(41)
    half = m.resample(30.0)
    assert len(half) == 21 and half.fps == 30.0
    assert np.allclose(half.rotations[1], m.rotations[2], atol=1e-9)
    double = m.resample(120.0)
    assert len(double) == 81
    assert np.allclose(double.trans[1], (m.trans[0] + m.trans[1]) / 2)
    assert np.allclose(double.rotations[2], m.rotations[1], atol=1e-9)


def test_mirror_twice_is_identity_and_swaps_sides():
    m = random_motion(5)
    back = m.mirrored().mirrored()
    assert np.allclose(back.rotations, m.rotations) and np.allclose(back.trans, m.trans)
    lw, rw = SMPL_JOINT_NAMES.index("left_wrist"), SMPL_JOINT_NAMES.index("right_wrist")
    rest = SmplMotion(np.tile(np.eye(3), (1, 24, 1, 1)), np.zeros((1, 3)))
    rest.rotations[0, 16] = axis_angle_to_matrix(np.array([0, 0, 1.0]))
    mj = rest.mirrored().joints()
    # Raising the left arm mirrors into raising the right arm by the same height.
    assert np.isclose(mj[0, rw, 1] - mj[0, 0, 1], rest.joints()[0, lw, 1], atol=0.02)
