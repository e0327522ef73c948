"""Rotation conversions, vectorised over any leading batch shape.

Representations and conventions:
- axis-angle: (..., 3), direction = axis, norm = angle in radians (SMPL's pose format).
- matrix: (..., 3, 3), rotating column vectors (v' = R @ v).
- quaternion: (..., 4) in **x, y, z, w** order (OSC, Unity, glTF), unit norm. Outputs have w >= 0.
- 6D: (..., 6), the first two columns of the matrix (Zhou et al. 2019), [c0x c0y c0z c1x c1y c1z].
- Euler: (..., 3), one angle per letter of `order`. Upper-case orders are intrinsic
  ("ZYX": R = Rz(a0) @ Ry(a1) @ Rx(a2); BVH channel lists read this way), lower-case
  orders are extrinsic ("xyz": rotate about fixed x, then y, then z, which is the same
  matrix as intrinsic "ZYX" with the angles reversed; TouchDesigner's "xyz" rotate order).
  All six Tait-Bryan orders are supported either way; proper Euler orders (XYX...) are not.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-8
_AXES = {"X": 0, "Y": 1, "Z": 2}


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = np.zeros_like(x)
    return np.stack([o, -z, y, z, o, -x, -y, x, o], axis=-1).reshape(v.shape[:-1] + (3, 3))


def axis_angle_to_matrix(aa: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, with a Taylor expansion near zero angle."""
    aa = np.asarray(aa, dtype=np.float64)
    theta = np.linalg.norm(aa, axis=-1)[..., None, None]
    k = _skew(aa)
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a * k + b * (k @ k)


def matrix_to_quaternion(m: np.ndarray) -> np.ndarray:
    """Numerically stable conversion (Shepperd): picks the largest of w, x, y, z to divide by."""
    m = np.asarray(m, dtype=np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    # Candidate quaternions (x, y, z, w) scaled by 4*component; choose the best conditioned.
    cand = np.stack(
        [
            np.stack(
                [
                    m[..., 2, 1] - m[..., 1, 2],
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 1, 0] - m[..., 0, 1],
                    1.0 + tr,
                ],
                -1,
            ),
            np.stack(
                [
                    1.0 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 2, 1] - m[..., 1, 2],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 0, 1] + m[..., 1, 0],
                    1.0 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                    m[..., 0, 2] - m[..., 2, 0],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1.0 - m00 - m11 + m22,
                    m[..., 1, 0] - m[..., 0, 1],
                ],
                -1,
            ),
        ],
        axis=-2,
    )
    choice = np.argmax(np.stack([tr, m00, m11, m22], -1), axis=-1)
    q = np.take_along_axis(cand, choice[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) to matrix; the input is normalised first."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    ).reshape(q.shape[:-1] + (3, 3))


def axis_angle_to_quaternion(aa: np.ndarray) -> np.ndarray:
    aa = np.asarray(aa, dtype=np.float64)
    theta = np.linalg.norm(aa, axis=-1, keepdims=True)
    half = 0.5 * theta
    small = theta < 1e-6
    scale = np.where(small, 0.5 - theta**2 / 48.0, np.sin(half) / np.where(small, 1.0, theta))
    q = np.concatenate([aa * scale, np.cos(half)], axis=-1)
    return np.where(q[..., 3:4] < 0, -q, q)


def quaternion_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """Shortest rotation: the angle is in [0, pi]."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)
    q = np.where(q[..., 3:4] < 0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    small = s < 1e-8
    scale = np.where(small, 2.0, angle / np.where(small, 1.0, s))
    return q[..., :3] * scale


def matrix_to_axis_angle(m: np.ndarray) -> np.ndarray:
    return quaternion_to_axis_angle(matrix_to_quaternion(m))


def matrix_to_6d(m: np.ndarray) -> np.ndarray:
    m = np.asarray(m, dtype=np.float64)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def sixd_to_matrix(d6: np.ndarray) -> np.ndarray:
    """Gram-Schmidt on the two stored columns; the third is their cross product."""
    d6 = np.asarray(d6, dtype=np.float64)
    a, b = d6[..., :3], d6[..., 3:6]
    c0 = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), _EPS)
    b = b - np.sum(c0 * b, axis=-1, keepdims=True) * c0
    c1 = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), _EPS)
    c2 = np.cross(c0, c1)
    return np.stack([c0, c1, c2], axis=-1)


def project_to_so3(m: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius norm) to a near-rotation 3x3: SVD with a determinant fix."""
    m = np.asarray(m, dtype=np.float64)
    u, _, vt = np.linalg.svd(m)
    det = np.linalg.det(u @ vt)
    d = np.ones(m.shape[:-2] + (3,))
    d[..., 2] = np.sign(det) + (det == 0)
    return (u * d[..., None, :]) @ vt


def _elementary(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    o, i = np.zeros_like(angle), np.ones_like(angle)
    if axis == 0:
        rows = [i, o, o, o, c, -s, o, s, c]
    elif axis == 1:
        rows = [c, o, s, o, i, o, -s, o, c]
    else:
        rows = [c, -s, o, s, c, o, o, o, i]
    return np.stack(rows, axis=-1).reshape(angle.shape + (3, 3))


def _parse_order(order: str) -> tuple[tuple[int, int, int], bool]:
    if len(order) != 3 or not (order.isupper() or order.islower()):
        raise ValueError(
            f"Euler order {order!r}: expected 3 letters, all upper (intrinsic) "
            "or all lower case (extrinsic), e.g. 'ZYX' or 'xyz'"
        )
    axes = tuple(_AXES.get(ch.upper(), -1) for ch in order)
    if -1 in axes or len(set(axes)) != 3:
        raise ValueError(
            f"Euler order {order!r}: expected a permutation of X, Y, Z (Tait-Bryan orders only)"
        )
    return axes, order.islower()  # type: ignore[return-value]


def euler_to_matrix(angles: np.ndarray, order: str = "ZYX", degrees: bool = True) -> np.ndarray:
    axes, extrinsic = _parse_order(order)
    a = np.asarray(angles, dtype=np.float64)
    if degrees:
        a = np.deg2rad(a)
    mats = [_elementary(ax, a[..., n]) for n, ax in enumerate(axes)]
    if extrinsic:  # first rotation applied first, about fixed axes: R = R3 @ R2 @ R1
        return mats[2] @ mats[1] @ mats[0]
    return mats[0] @ mats[1] @ mats[2]


def matrix_to_euler(m: np.ndarray, order: str = "ZYX", degrees: bool = True) -> np.ndarray:
    """Inverse of `euler_to_matrix`; the middle angle is in [-90, 90] degrees.

    At gimbal lock (middle angle +-90) the last angle is set to 0 and the first carries
    the whole remaining rotation.
    """
    axes, extrinsic = _parse_order(order)
    m = np.asarray(m, dtype=np.float64)
    i, j, k = axes[::-1] if extrinsic else axes
    # Sign of the permutation (i, j, k) of (0, 1, 2).
    s = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    sin_b = np.clip(s * m[..., i, k], -1.0, 1.0)
    b = np.arcsin(sin_b)
    locked = np.abs(sin_b) > 1.0 - 1e-9
    a = np.where(
        locked,
        np.arctan2(s * m[..., k, j], m[..., j, j]),
        np.arctan2(-s * m[..., j, k], m[..., k, k]),
    )
    c = np.where(locked, 0.0, np.arctan2(-s * m[..., i, j], m[..., i, i]))
    out = np.stack([a, b, c], axis=-1)
    if extrinsic:
        out = out[..., ::-1]
    return np.rad2deg(out) if degrees else out


def quaternion_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product q1 * q2 (x, y, z, w), i.e. the rotation q2 followed by q1."""
    x1, y1, z1, w1 = np.moveaxis(np.asarray(q1, dtype=np.float64), -1, 0)
    x2, y2, z2, w2 = np.moveaxis(np.asarray(q2, dtype=np.float64), -1, 0)
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=-1,
    )


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical linear interpolation between unit quaternions along the shorter arc.

    `t` broadcasts against the batch shape (a trailing axis of size 1 is added for you).
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    theta = np.arccos(dot)
    sin_t = np.sin(theta)
    near = sin_t < 1e-6  # nearly identical: linear interpolation is exact enough
    safe = np.where(near, 1.0, sin_t)
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(near, t, np.sin(t * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation matrix taking direction `a` onto direction `b` (both (..., 3))."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), _EPS)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), _EPS)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    c = np.sum(a * b, axis=-1, keepdims=True)
    # Opposite directions: rotate by pi about any axis perpendicular to a.
    helper = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    perp = np.cross(a, helper)
    perp = perp / np.linalg.norm(perp, axis=-1, keepdims=True)
    opposite = (s < 1e-9) & (c < 0)
    unit_axis = np.where(s < 1e-9, perp, axis / np.maximum(s, _EPS))
    angle = np.where(opposite, np.pi, np.arctan2(s, c))
    angle = np.where((s < 1e-9) & (c > 0), 0.0, angle)
    return axis_angle_to_matrix(unit_axis * angle)
