"""Pure geometry of the renderer: keystone homography and clip-space warp, cameras, body
segments, monitor choice. No OpenGL here."""

import numpy as np
import pytest

from livedance.errors import InputError
from livedance.render import body
from livedance.render.camera import CameraRig, preset_view, view_proj
from livedance.render.keystone import IDENTITY, Keystone, check_corners, homography, warp_matrix
from livedance.render.window import Monitor, pick_monitor, rest_pose


def test_homography_maps_the_unit_square_onto_the_corners():
    corners = [0.1, 0.05, 0.95, 0.0, 1.0, 1.0, 0.0, 0.9]
    h = homography(corners)
    for (u, v), (x, y) in zip(
        [(0, 0), (1, 0), (1, 1), (0, 1)], np.reshape(corners, (4, 2)), strict=True
    ):
        p = h @ (u, v, 1)
        assert p[:2] / p[2] == pytest.approx((x, y), abs=1e-9)
    assert np.allclose(warp_matrix(IDENTITY), np.eye(4))


def test_warp_matrix_moves_clip_points_like_the_homography_and_keeps_depth_order():
    corners = [0.1, 0.05, 0.95, 0.0, 1.0, 1.0, 0.0, 0.9]
    m = warp_matrix(corners)
    h = homography(corners)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, y, z = rng.uniform(-1, 1, 3)
        w = rng.uniform(0.5, 3)
        out = m @ (x * w, y * w, z * w, w)
        uv = h @ ((x + 1) / 2, (y + 1) / 2, 1)
        assert out[:2] / out[3] == pytest.approx(uv[:2] / uv[2] * 2 - 1, abs=1e-9)
        assert -1 <= out[2] / out[3] <= 1
        # Two depths along the same pixel keep their order.
        near = m @ (x * w, y * w, (z - 0.1) * w, w)
        assert near[2] / near[3] < out[2] / out[3]


@pytest.mark.parametrize(
    "bad",
    [
        [0, 0, 1, 0, 0, 1, 1, 1],  # crossed (bow-tie)
        [0, 0, 1, 0, 1, 1],  # too few
        [0, 0, 1, 0, 1, 1, 0, float("nan")],
        [0, 0, 5, 0, 1, 1, 0, 1],
    ],
)
def test_bad_corners_are_refused_with_a_reason(bad):
    with pytest.raises(ValueError, match="keystone"):
        check_corners(bad)


def test_keystone_nudge_refuses_a_fold_and_resets():
    k = Keystone()
    assert k.is_identity
    assert k.nudge(0.05, 0.02, corner=2)
    assert not k.is_identity and k.corners[4] == pytest.approx(1.05)
    assert not k.nudge(-2.0, -1.5, corner=2)  # would fold the quad: refused, unchanged
    assert k.corners[4] == pytest.approx(1.05)
    k.reset()
    assert k.is_identity


def test_camera_eases_to_a_new_preset_and_follows_the_dancer():
    rig = CameraRig("front")
    root = np.array([0.0, 0.9, 0.0])
    rig.update(root, 0.0, 1 / 60)
    rig.set_preset("top")
    v1 = rig.update(root, 0.0, 1 / 60)
    top = preset_view("top")
    assert 0 < v1.elevation < top.elevation  # on the way, not a cut
    for _ in range(600):
        v = rig.update(np.array([2.0, 0.9, 1.0]), 0.0, 1 / 60)
    assert v.elevation == pytest.approx(top.elevation, abs=1e-3)
    assert rig.target[[0, 2]] == pytest.approx([2.0, 1.0], abs=1e-3)
    with pytest.raises(ValueError, match="camera 'side'"):
        rig.set_preset("side")


def test_front_camera_sees_the_dancers_left_on_the_right():
    p = rest_pose()
    vp, _ = view_proj(preset_view("front"), np.array([0, 0.9, 0]), 16 / 9)

    def sx(j):
        c = vp @ np.append(p[j], 1)
        return c[0] / c[3]

    # Facing the audience (+z), the dancer's left hand (+x) is on the viewer's right.
    assert sx(22) > 0.1 and sx(23) < -0.1


def test_body_segments_follow_the_skeleton():
    p = rest_pose()
    seg = body.segments(p)
    assert seg.shape == (body.N_SEGMENTS, 8)
    assert np.allclose(seg[:-1, 0:3], p[body.BONES[:, 0]])
    assert np.allclose(seg[:-1, 3:6], p[body.BONES[:, 1]])
    assert seg[-1, 1] > p[15, 1]  # the head sphere sits above the head joint
    verts, idx = body.capsule_mesh()
    assert idx.max() < len(verts) and np.allclose(np.linalg.norm(verts[:, 3:], axis=1), 1)


def test_pick_monitor_by_index_or_name_and_lists_them_when_wrong():
    mons = [Monitor(0, "eDP-1", 1920, 1080, 60, None), Monitor(1, "HDMI-1", 1280, 720, 60, None)]
    assert pick_monitor("", mons).index == 0
    assert pick_monitor("1", mons).name == "HDMI-1"
    assert pick_monitor("hdmi", mons).index == 1
    with pytest.raises(InputError, match=r"monitor 5: no such monitor; monitors: 0: eDP-1"):
        pick_monitor("5", mons)
    with pytest.raises(InputError, match="HDMI-1 1280x720"):
        pick_monitor("DP-9", mons)
