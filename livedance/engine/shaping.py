"""The forecast side's corrections: what happens to a model step's frames between the
model and the timeline the display reads, in the order `MotionState` applies them.

1. check: a forecast with NaN/inf or exploding values is dropped and the dancer re-seeded
   (`guard.broken`);
2. seam smoothing for a model with several frames per token (`smooth_frames`);
3. forecast smoothing along time (`smooth_forecast`, [engine] forecast_smoothing);
4. rotation re-projection (every 3x3 block back onto a rotation);
5. placement where the shown dancer stands and faces (`place`), when it lands;
6. the takeover from the shown motion (`takeover`, [engine] crossfade_frames);
7. the motion limit (`limit_motion`: no joint turns or root steps faster than capture).
"""

from __future__ import annotations

import numpy as np

from livedance.motion.rotations import (
    matrix_to_quaternion,
    quaternion_multiply,
    quaternion_to_matrix,
    slerp,
)
from livedance.motion.vector import from_motion_vector, to_motion_vector

# The fastest a joint may turn and the root may travel in one frame (60 FPS) as shown:
# 0.19 % of the CMU dance capture's joint-frames turn faster, 0.1 % of its root steps
# are longer. A predicted rotation near the 9-number output's singular set can flip by
# up to 180 degrees in one frame, and a predicted root can jump 0.7 m: both played as
# pops (and were most of the foot skating measured: PFC 3.5x real dance's -> 1.3x).
MAX_TURN_DEG = 20.0
MAX_STEP_M = 0.06
# A joint that turns further than this in one frame flipped (no dancer turns a quarter
# turn in 17 ms): the flip is dropped from that frame and every later one, as a root jump
# is. Followed at MAX_TURN_DEG instead, a persistent 180-degree flip of the root played
# as a whole-body spin in 9 frames (hands at 18 m/s), live about once a minute.
FLIP_DEG = 90.0


def takeover(new: np.ndarray, at: np.ndarray, vel: np.ndarray, span: int) -> np.ndarray:
    """`new` (T, 219) frames from the frame where they take over from a motion that is at
    `at` there, moving by `vel` a frame: the difference in pose and in velocity decays to
    nothing over `span` frames along a cubic (C1: the display neither jumps nor jerks),
    then `new` plays as it is. Rotations are re-projected where blended. (`land` places a
    forecast where the shown dancer stands and faces first, so the root's horizontal
    offset is nothing by then.)"""
    if not len(new):
        return new
    d0 = at - new[0]
    nv = new[1] - new[0] if len(new) > 1 else np.zeros_like(vel)
    v0 = vel - nv  # per frame
    n = min(len(new), span)
    tau = np.arange(n, dtype=np.float32)[:, None] / span
    h00 = 2 * tau**3 - 3 * tau**2 + 1  # cubic Hermite: value 1 -> 0, slope 0 at both ends
    h10 = tau**3 - 2 * tau**2 + tau  # slope 1 -> 0 (in units of the span)
    out = new.copy()
    out[:n] = new[:n] + h00 * d0 + h10 * (v0 * span)
    t2, r2 = from_motion_vector(out[:n])
    out[:n] = to_motion_vector(t2, r2)
    return out.astype(np.float32)


def limit_motion(pred: np.ndarray, last: np.ndarray) -> np.ndarray:
    """`pred` (N, 219) following the frame `last`, with no joint turning more than
    MAX_TURN_DEG in a frame (a faster turn is followed at that rate; a turn over FLIP_DEG
    in a frame is a flip of the output, taken off that frame and every later one of the
    joint) and no horizontal root step over MAX_STEP_M (the excess is taken off that
    frame and every later one: a jump of the root is an error about where the dancer
    stands, not a move, so it is dropped)."""
    trans, rots = from_motion_vector(pred, project=False)
    t0, r0 = from_motion_vector(last[None], project=False)
    steps = np.diff(np.concatenate([t0, trans]), axis=0)
    h = np.linalg.norm(steps[:, [0, 2]], axis=1)
    over = h > MAX_STEP_M
    if over.any():
        excess = np.where(over, 1.0 - MAX_STEP_M / np.maximum(h, 1e-9), 0.0)[:, None]
        trans = trans.copy()
        trans[:, [0, 2]] -= np.cumsum(excess * steps[:, [0, 2]], axis=0)
    q = matrix_to_quaternion(rots)
    prev = matrix_to_quaternion(r0[0])
    cap, flip_at = np.radians(MAX_TURN_DEG), np.radians(FLIP_DEG)
    changed = over.any()
    for i in range(len(q)):
        dot = np.abs(np.sum(prev * q[i], axis=-1))
        angle = 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))
        flip = angle > flip_at
        if flip.any():  # the joint's rotation from here on, without the flip
            inv_prev = prev * np.array([-1.0, -1.0, -1.0, 1.0])
            undo = quaternion_multiply(q[i], inv_prev) * np.array([-1.0, -1.0, -1.0, 1.0])
            q[i:, flip] = quaternion_multiply(undo[flip], q[i:, flip])
            angle = np.where(flip, 0.0, angle)
            changed = True
        fast = angle > cap
        if fast.any():
            frac = np.where(fast, cap / np.maximum(angle, 1e-9), 1.0)
            q[i] = slerp(prev, q[i], frac)
            changed = True
        prev = q[i]
    if not changed:
        return pred
    return to_motion_vector(trans, quaternion_to_matrix(q)).astype(np.float32)


def smooth_forecast(pred: np.ndarray, passes: int) -> np.ndarray:
    """`passes` [1, 2, 1] / 4 filters along time over a forecast (its ends held): the
    model's frames tremble about their path (a raw forecast's acceleration is ~3.5x real
    dance's for its speed; 2 passes take it to real dance's ratio, and the default 1, with
    a livelier vigour, keeps the speed), and every tremble would show."""
    x = pred
    for _ in range(passes):
        x = _smooth_121(x, x[0])
    return np.asarray(x, np.float32)


def _smooth_121(x: np.ndarray, before: np.ndarray) -> np.ndarray:
    """One [1, 2, 1] / 4 pass along time, `before` ahead of the first row, the last held."""
    p = np.concatenate([before[None], x, x[-1:]])
    return 0.25 * p[:-2] + 0.5 * p[1:-1] + 0.25 * p[2:]


def smooth_frames(pred: np.ndarray, last: np.ndarray) -> np.ndarray:
    """A [1, 2, 1] / 4 filter along time over the forecast (the committed frame before it
    and the forecast's end held at the edges): a model that predicts two frames per token
    puts a small seam between its tokens, which would otherwise show as a 30 Hz tremble."""
    return _smooth_121(pred, last).astype(np.float32)


def heading(vec: np.ndarray) -> float:
    """Yaw (radians about +y) of the pelvis's facing in a motion vector."""
    return float(np.arctan2(vec[5], vec[11]))  # root rotation column 2: x and z


def place(x: np.ndarray, k: int, xz: np.ndarray, yaw: float) -> np.ndarray:
    """`x` (T, 219) moved and turned about y so frame k stands at `xz` facing `yaw` (feet
    stay on the floor: y unchanged)."""
    turn = yaw - heading(x[k])
    c, s = np.cos(turn), np.sin(turn)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], np.float32)
    out = x.copy()
    rel = x[:, [0, 2]] - x[k, [0, 2]]
    out[:, 0] = rot[0, 0] * rel[:, 0] + rot[0, 2] * rel[:, 1] + xz[0]
    out[:, 2] = rot[2, 0] * rel[:, 0] + rot[2, 2] * rel[:, 1] + xz[1]
    out[:, 3:12] = (rot @ x[:, 3:12].reshape(-1, 3, 3)).reshape(-1, 9)
    return out


def align_to(seed: np.ndarray, here: np.ndarray) -> np.ndarray:
    """`seed` (T, 219) moved and turned about y so its last frame stands where the motion
    vector `here` stands and faces where it faces."""
    return place(seed, -1, here[[0, 2]], heading(here))
