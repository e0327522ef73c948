"""Corner-pin (keystone) warp: the homography that maps the unit square onto four output
corners, its inverse for the output pass, and live nudging of one corner at a time."""

from __future__ import annotations

import numpy as np

from livedance.config import IDENTITY_KEYSTONE as IDENTITY  # corners BL, BR, TR, TL


def homography(corners) -> np.ndarray:
    """3x3 H with H @ (u, v, 1) ~ corner for the unit square's corners (0,0), (1,0), (1,1),
    (0,1) in that order. Corners are normalised output coordinates (0..1, y up)."""
    c = np.asarray(corners, float).reshape(4, 2)
    src = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], float)
    a = np.zeros((8, 8))
    b = np.zeros(8)
    for i, ((x, y), (X, Y)) in enumerate(zip(src, c, strict=True)):
        a[2 * i] = (x, y, 1, 0, 0, 0, -x * X, -y * X)
        a[2 * i + 1] = (0, 0, 0, x, y, 1, -x * Y, -y * Y)
        b[2 * i], b[2 * i + 1] = X, Y
    try:
        h = np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        raise ValueError(
            f"keystone corners {c.ravel().tolist()}: degenerate (three in a line or two the same)"
        ) from None
    return np.append(h, 1.0).reshape(3, 3)


def check_corners(corners) -> tuple[float, ...]:
    c = np.asarray(corners, float).ravel()
    if c.shape != (8,) or not np.all(np.isfinite(c)):
        raise ValueError(
            f"keystone {list(corners)!r}: needs 8 finite numbers (x, y of four corners)"
        )
    if np.any(c < -1.0) or np.any(c > 2.0):
        raise ValueError(f"keystone {c.tolist()}: corners must lie within -1..2")
    homography(c)  # raises if degenerate
    # A fold-over (non-convex quad) would mirror part of the picture: refuse it.
    q = c.reshape(4, 2)
    e1 = np.roll(q, -1, axis=0) - q
    e2 = np.roll(q, -2, axis=0) - np.roll(q, -1, axis=0)
    cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    if not (all(x > 0 for x in cross) or all(x < 0 for x in cross)):
        raise ValueError(f"keystone {c.tolist()}: the corners do not form a convex quad")
    return tuple(float(x) for x in c)


class Keystone:
    """Live corner-pin state: select a corner (0..3), nudge it, reset; `is_identity` lets
    the renderer skip the output pass."""

    def __init__(self, corners=IDENTITY) -> None:
        self.corners = list(check_corners(corners))
        self.selected = 0
        self._inverse = np.linalg.inv(homography(self.corners))

    @property
    def is_identity(self) -> bool:
        return np.allclose(self.corners, IDENTITY, atol=1e-6)

    @property
    def inverse(self) -> np.ndarray:
        return self._inverse

    def set(self, corners) -> None:
        self.corners = list(check_corners(corners))
        self._inverse = np.linalg.inv(homography(self.corners))

    def nudge(self, dx: float, dy: float, corner: int | None = None) -> bool:
        """Move a corner; a move that would break the quad is refused (returns False)."""
        k = self.selected if corner is None else corner
        c = list(self.corners)
        c[2 * k] += dx
        c[2 * k + 1] += dy
        try:
            self.set(c)
        except ValueError:
            return False
        return True

    def reset(self) -> None:
        self.set(IDENTITY)


def warp_matrix(corners) -> np.ndarray:
    """The 4x4 clip-space matrix that corner-pins the rendered frame: the homography in NDC
    applied to (x, y, w); z is scaled by the smallest w'/w over the frame so depth keeps its
    order per pixel and stays inside the clip range. Free compared with an extra pass."""
    h = homography(corners)
    t = np.array([[2.0, 0, -1], [0, 2.0, -1], [0, 0, 1]])
    k = t @ h @ np.linalg.inv(t)
    k /= k[2, 2]
    corners_ndc = np.array([(-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)], float)
    wscale = (corners_ndc @ k[2]).min()
    m = np.zeros((4, 4))
    m[np.ix_([0, 1, 3], [0, 1, 3])] = k
    m[2, 2] = max(wscale, 1e-3)
    return m
