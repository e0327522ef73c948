import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from livedance.motion import rotations as r

RNG = np.random.default_rng(7)
AA = RNG.normal(size=(500, 3)) * 1.2
MATS = Rotation.from_rotvec(AA).as_matrix()  # independent reference


def test_axis_angle_to_matrix_matches_scipy():
    assert np.allclose(r.axis_angle_to_matrix(AA), MATS, atol=1e-12)


def test_axis_angle_near_zero_is_stable():
    tiny = np.array([[1e-9, 0, 0], [0, 0, 0]])
    assert np.allclose(r.axis_angle_to_matrix(tiny), np.eye(3), atol=1e-8)
    assert np.allclose(r.matrix_to_axis_angle(np.eye(3)), 0.0)


def test_quaternion_matches_scipy_xyzw_with_positive_w():
    q = r.matrix_to_quaternion(MATS)
    ref = Rotation.from_matrix(MATS).as_quat()
    ref = np.where(ref[:, 3:] < 0, -ref, ref)
    assert np.allclose(q, ref, atol=1e-12)
    assert np.all(q[:, 3] >= 0)
    assert np.allclose(r.quaternion_to_matrix(q), MATS, atol=1e-12)
    assert np.allclose(r.axis_angle_to_quaternion(AA), q, atol=1e-12)


def test_matrix_to_quaternion_near_pi_rotations():
    aa = np.array([[np.pi - 1e-7, 0, 0], [0, np.pi, 0], [0, 0, -np.pi + 1e-9]])
    m = r.axis_angle_to_matrix(aa)
    assert np.allclose(r.quaternion_to_matrix(r.matrix_to_quaternion(m)), m, atol=1e-9)
    assert np.allclose(r.axis_angle_to_matrix(r.matrix_to_axis_angle(m)), m, atol=1e-9)


def test_axis_angle_round_trip_angle_in_range():
    back = r.matrix_to_axis_angle(MATS)
    assert np.all(np.linalg.norm(back, axis=-1) <= np.pi + 1e-12)
    assert np.allclose(r.axis_angle_to_matrix(back), MATS, atol=1e-12)


def test_6d_round_trip_and_gram_schmidt():
    d6 = r.matrix_to_6d(MATS)
    assert d6.shape == (500, 6)
    assert np.allclose(r.sixd_to_matrix(d6), MATS, atol=1e-12)
    noisy = r.sixd_to_matrix(d6 * 3.0 + RNG.normal(scale=1e-3, size=d6.shape))
    assert np.allclose(noisy @ np.swapaxes(noisy, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(noisy), 1.0)


@pytest.mark.parametrize(
    "order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "xyz", "xzy", "yxz", "yzx", "zxy", "zyx"]
)
def test_euler_all_tait_bryan_orders_match_scipy(order):
    ang = r.matrix_to_euler(MATS, order)
    assert np.allclose(r.euler_to_matrix(ang, order), MATS, atol=1e-10)
    ref = Rotation.from_euler(order, ang, degrees=True).as_matrix()
    assert np.allclose(ref, MATS, atol=1e-10)
    assert np.all(np.abs(ang[:, 1]) <= 90 + 1e-9)


def test_euler_gimbal_lock_still_reconstructs():
    ang = np.array([[30.0, 90.0, 20.0], [-45.0, -90.0, 10.0]])
    m = r.euler_to_matrix(ang, "XYZ")
    assert np.allclose(r.euler_to_matrix(r.matrix_to_euler(m, "XYZ"), "XYZ"), m, atol=1e-7)


def test_euler_bad_order_is_clear():
    with pytest.raises(ValueError, match="Tait-Bryan"):
        r.euler_to_matrix(np.zeros(3), "XYX")
    with pytest.raises(ValueError, match="upper"):
        r.euler_to_matrix(np.zeros(3), "XyZ")


def test_project_to_so3_fixes_noise_and_reflection():
    noisy = MATS + RNG.normal(scale=0.05, size=MATS.shape)
    p = r.project_to_so3(noisy)
    assert np.allclose(p @ np.swapaxes(p, 1, 2), np.eye(3), atol=1e-10)
    assert np.allclose(np.linalg.det(p), 1.0)
    # The projection is the nearest rotation: closer than the original clean matrix.
    dist = np.linalg.norm(p - noisy, axis=(1, 2))
    assert np.all(dist <= np.linalg.norm(MATS - noisy, axis=(1, 2)) + 1e-12)
    reflect = np.diag([1.0, 1.0, -1.0])
    assert np.isclose(np.linalg.det(r.project_to_so3(reflect)), 1.0)
    assert np.allclose(r.project_to_so3(MATS), MATS, atol=1e-12)


def test_slerp_matches_scipy_and_endpoints():
    from scipy.spatial.transform import Slerp

    q0 = r.matrix_to_quaternion(MATS[:50])
    q1 = r.matrix_to_quaternion(MATS[50:100])
    assert np.allclose(r.slerp(q0, q1, 0.0), q0, atol=1e-12)
    assert np.allclose(np.abs(np.sum(r.slerp(q0, q1, 1.0) * q1, -1)), 1.0)
    for k in range(5):
        s = Slerp([0, 1], Rotation.from_quat([q0[k], q1[k]]))
        ref = s([0.3]).as_matrix()[0]
        got = r.quaternion_to_matrix(r.slerp(q0[k], q1[k], 0.3))
        assert np.allclose(got, ref, atol=1e-10)
    same = r.slerp(q0, q0, 0.5)
    assert np.allclose(np.abs(np.sum(same * q0, -1)), 1.0)


def test_quaternion_multiply_composes_like_matrices():
    qa, qb = r.matrix_to_quaternion(MATS[:10]), r.matrix_to_quaternion(MATS[10:20])
    assert np.allclose(
        r.quaternion_to_matrix(r.quaternion_multiply(qa, qb)), MATS[:10] @ MATS[10:20], atol=1e-12
    )


def test_rotation_between_including_opposite():
    a = RNG.normal(size=(100, 3))
    b = RNG.normal(size=(100, 3))
    rot = r.rotation_between(a, b)
    out = (rot @ a[..., None])[..., 0]
    assert np.allclose(
        out / np.linalg.norm(out, axis=1, keepdims=True),
        b / np.linalg.norm(b, axis=1, keepdims=True),
        atol=1e-10,
    )
    flip = r.rotation_between(np.array([0.0, 1, 0]), np.array([0.0, -1, 0]))
    assert np.allclose(flip @ [0, 1, 0], [0, -1, 0], atol=1e-12)
    assert np.allclose(r.rotation_between(np.array([1.0, 0, 0]), np.array([2.0, 0, 0])), np.eye(3))
