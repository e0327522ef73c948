"""The paper's dance metrics (AI Choreographer, section 5), with the reference code's known
defects fixed.

- Kinetic features (72-d per sequence): for each of the 24 joints, the mean horizontal and
  vertical kinetic energy (0.5 v^2 per unit mass, y-up) and the mean acceleration
  magnitude ("energy expenditure"). Fixed: the reference computes the acceleration as
  `p[i] - p[i-1] / dt` (operator precedence), so a third of its features measure distance
  from the origin; here a = (v[i] - v[i-1]) / dt.
- Geometric features: boolean relational features in the style of Mueller et al. (2005)
  (which side of a body plane a limb is, whether it bends, whether it moves fast), each
  averaged over the sequence. Fixed: the reference uses a 1/120 s frame time on 60 FPS
  data; here the frame time is 1/fps. Thresholds are in units of the humerus length, as
  in the reference. The set is ours (36 features), not a copy of the reference's list.
- FID_k / FID_g: Frechet distance between real and generated feature distributions, both
  normalised by the real set's mean and std. Dist_k / Dist_g: mean pairwise Euclidean
  distance between generated sequences' (normalised) features.
- BeatAlign: kinematic beats are local minima of the Gaussian-smoothed (sigma 5 frames)
  mean joint speed. Motion->music (the paper): the mean over kinematic beats of
  exp(-d^2 / (2 sigma^2)), d the distance in frames to the nearest music beat, sigma = 3
  at 60 FPS (scaled with fps). Music->motion (follow-up work): the same over music beats.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from livedance.motion.kinematic import beat_align, motion_beats
from livedance.motion.skeleton import SMPL_JOINT_NAMES

J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}


def kinetic_features(joints: np.ndarray, fps: float = 60.0) -> np.ndarray:
    """(T, 24, 3) joint positions (m, y-up) -> (72,)."""
    dt = 1.0 / fps
    v = np.diff(joints, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    h_ke = 0.5 * np.mean(v[..., 0] ** 2 + v[..., 2] ** 2, axis=0)
    v_ke = 0.5 * np.mean(v[..., 1] ** 2, axis=0)
    energy = np.mean(np.linalg.norm(a, axis=-1), axis=0)
    return np.stack([h_ke, v_ke, energy], axis=1).reshape(-1)


def _plane_side(p: np.ndarray, a: int, b: int, c: int, q: int) -> np.ndarray:
    """Signed distance of joint q from the plane through joints a, b, c."""
    n = np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a])
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    return np.sum((p[:, q] - p[:, a]) * n, axis=-1)


def _angle(p: np.ndarray, a: int, b: int, c: int) -> np.ndarray:
    """Angle at joint b between bones b->a and b->c (degrees)."""
    u, w = p[:, a] - p[:, b], p[:, c] - p[:, b]
    cos = np.sum(u * w, -1) / np.maximum(
        np.linalg.norm(u, axis=-1) * np.linalg.norm(w, axis=-1), 1e-9
    )
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def geometric_features(joints: np.ndarray, fps: float = 60.0) -> np.ndarray:
    """(T, 24, 3) -> (36,): the fraction of frames each relational feature holds."""
    p = joints
    hum = np.mean(np.linalg.norm(p[:, J["left_elbow"]] - p[:, J["left_shoulder"]], axis=-1))
    hum = max(float(hum), 1e-3)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=-1) * fps / hum  # humerus lengths / s
    speed = np.concatenate([speed[:1], speed])
    feats = []
    for side in ("left", "right"):
        o = "right" if side == "left" else "left"
        hand, foot = J[f"{side}_wrist"], J[f"{side}_ankle"]
        # Foot in front of / behind the plane of the other leg and the pelvis.
        feats.append(_plane_side(p, J["pelvis"], J[f"{o}_hip"], J[f"{o}_ankle"], foot) > 0.38 * hum)
        feats.append(
            _plane_side(p, J["pelvis"], J[f"{o}_hip"], J[f"{o}_ankle"], foot) < -0.38 * hum
        )
        # Hand in front of / behind the torso plane.
        feats.append(_plane_side(p, J["neck"], J["left_hip"], J["right_hip"], hand) > hum)
        feats.append(_plane_side(p, J["neck"], J["left_hip"], J["right_hip"], hand) < -0.5 * hum)
        # Hand above the head / above the neck / below the hip.
        feats.append(p[:, hand, 1] > p[:, J["head"], 1] + 0.2 * hum)
        feats.append(p[:, hand, 1] > p[:, J["neck"], 1])
        feats.append(p[:, hand, 1] < p[:, J["pelvis"], 1])
        # Hand far sideways from the body.
        feats.append(np.abs(p[:, hand, 0] - p[:, J["spine3"], 0]) > 1.2 * hum)
        # Elbow and knee bent.
        feats.append(_angle(p, J[f"{side}_shoulder"], J[f"{side}_elbow"], hand) < 110)
        feats.append(_angle(p, J[f"{side}_hip"], J[f"{side}_knee"], foot) < 120)
        # Foot raised: above the other ankle / above the other knee.
        feats.append(p[:, foot, 1] > p[:, J[f"{o}_ankle"], 1] + 0.2 * hum)
        feats.append(p[:, foot, 1] > p[:, J[f"{o}_knee"], 1])
        # Hand and foot moving fast.
        feats.append(speed[:, hand] > 1.8)
        feats.append(speed[:, foot] > 1.8)
    # Hands apart / together; feet apart; hands crossed; root moving; crouch; jump.
    lw, rw = J["left_wrist"], J["right_wrist"]
    feats.append(np.linalg.norm(p[:, lw] - p[:, rw], axis=-1) > 2.5 * hum)
    feats.append(np.linalg.norm(p[:, lw] - p[:, rw], axis=-1) < 0.6 * hum)
    feats.append(
        np.linalg.norm(p[:, J["left_ankle"]] - p[:, J["right_ankle"]], axis=-1) > 1.5 * hum
    )
    feats.append(p[:, lw, 0] < p[:, rw, 0])  # left hand right of the right hand
    feats.append(speed[:, J["pelvis"]] > 1.0)
    pel = p[:, J["pelvis"], 1] - np.minimum(p[:, J["left_ankle"], 1], p[:, J["right_ankle"], 1])
    feats.append(pel < 0.8 * np.median(pel))
    feats.append(
        np.minimum(p[:, J["left_ankle"], 1], p[:, J["right_ankle"], 1])
        > np.percentile(np.minimum(p[:, J["left_ankle"], 1], p[:, J["right_ankle"], 1]), 10)
        + 0.3 * hum
    )
    feats.append(_angle(p, J["neck"], J["pelvis"], J["left_knee"]) < 140)  # bent forward
    return np.mean(np.stack(feats, axis=1).astype(np.float64), axis=0)


def _normalize(real: np.ndarray, gen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = real.mean(axis=0)
    std = real.std(axis=0)
    std = np.where(std < 1e-8, 1.0, std)
    return (real - mean) / std, (gen - mean) / std


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Frechet distance between Gaussians fitted to the rows of a and b."""
    mu1, mu2 = a.mean(0), b.mean(0)
    s1 = np.atleast_2d(np.cov(a, rowvar=False)) if len(a) > 1 else np.zeros((a.shape[1],) * 2)
    s2 = np.atleast_2d(np.cov(b, rowvar=False)) if len(b) > 1 else np.zeros((b.shape[1],) * 2)
    w, v = np.linalg.eigh(s1)
    s1h = (v * np.sqrt(np.clip(w, 0, None))) @ v.T
    m = s1h @ s2 @ s1h
    ev = np.linalg.eigvalsh((m + m.T) / 2)
    tr_covmean = np.sum(np.sqrt(np.clip(ev, 0, None)))
    fid = float(np.sum((mu1 - mu2) ** 2) + np.trace(s1) + np.trace(s2) - 2 * tr_covmean)
    return max(fid, 0.0)  # rounding can leave a tiny negative for identical sets


def mean_pairwise_distance(x: np.ndarray) -> float:
    if len(x) < 2:
        return 0.0
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    return float(d[np.triu_indices(len(x), 1)].mean())


def evaluate(
    generated: list[np.ndarray],
    real: list[np.ndarray],
    fps: float = 60.0,
    music_beats: list[np.ndarray | None] | None = None,
) -> dict:
    """Metrics of generated joint sequences against real ones. `music_beats[i]` (frame
    indices) pairs with `generated[i]` for BeatAlign."""
    kg = np.array([kinetic_features(j, fps) for j in generated])
    kr = np.array([kinetic_features(j, fps) for j in real])
    gg = np.array([geometric_features(j, fps) for j in generated])
    gr = np.array([geometric_features(j, fps) for j in real])
    kr_n, kg_n = _normalize(kr, kg)
    gr_n, gg_n = _normalize(gr, gg)
    out: dict[str, Any] = {
        "FID_k": frechet_distance(kr_n, kg_n),
        "FID_g": frechet_distance(gr_n, gg_n),
        "Dist_k": mean_pairwise_distance(kg_n),
        "Dist_g": mean_pairwise_distance(gg_n),
        "n_generated": len(generated),
        "n_real": len(real),
    }
    if music_beats is not None:
        m2m, mu2m = [], []
        for j, mb in zip(generated, music_beats, strict=True):
            if mb is None:
                continue
            kb = motion_beats(j)
            m2m.append(beat_align(kb, mb, fps))
            mu2m.append(beat_align(mb, kb, fps))
        if m2m:
            out["BeatAlign"] = {
                "motion_to_music": float(np.mean(m2m)),
                "music_to_motion": float(np.mean(mu2m)),
            }
    return out


def foot_skating(joints: np.ndarray, fps: float = 60.0) -> float:
    """PFC, the physical foot contact score of EDGE (Tseng et al., CVPR 2023): per frame,
    the slower (horizontal speed) joint of each foot, left times right, times the root's
    acceleration (upward part only, scaled by the clip's largest); the mean over frames.
    Low when one foot is planted while the body accelerates. Computed as EDGE does, at
    30 frames per second (every other frame of 60 FPS motion), y up here."""
    step = max(1, int(round(fps / 30.0)))
    j = np.asarray(joints, np.float64)[::step]
    dt = step / fps
    if len(j) < 4:
        return 0.0
    root_v = np.diff(j[:, 0], axis=0) / dt
    root_a = np.diff(root_v, axis=0) / dt
    root_a[:, 1] = np.maximum(root_a[:, 1], 0.0)  # falling is free: only upward counts
    root_a = np.linalg.norm(root_a, axis=-1)
    root_a = root_a / max(float(root_a.max()), 1e-9)
    feet = j[:, [7, 10, 8, 11]][:, :, [0, 2]]  # ankles and toes, horizontal
    foot_v = np.linalg.norm(feet[2:] - feet[1:-1], axis=-1)
    left = np.minimum(foot_v[:, 0], foot_v[:, 1])
    right = np.minimum(foot_v[:, 2], foot_v[:, 3])
    return float(np.mean(left * right * root_a))


# What the paper's metrics cannot see and an audience sees first: a frame in which the
# whole body jumps. A pop is a frame step whose mean joint speed is over POP_RATIO times
# the median of the surrounding POP_WINDOW_S and over POP_MIN_SPEED (m/s): a fast move is
# fast for several frames, a pop for one or two.
POP_RATIO = 3.0
POP_MIN_SPEED = 1.5
POP_WINDOW_S = 0.5


def frame_speed(joints: np.ndarray, fps: float = 60.0) -> np.ndarray:
    """Mean joint speed (m/s) of each frame step of (T, J, 3) positions: (T - 1,)."""
    j = np.asarray(joints, np.float64)
    return np.linalg.norm(np.diff(j, axis=0), axis=-1).mean(axis=-1) * fps


def pop_frames(joints: np.ndarray, fps: float = 60.0) -> np.ndarray:
    """Indices of the frame steps that pop (step i moves frame i to frame i + 1)."""
    s = frame_speed(joints, fps)
    if len(s) < 3:
        return np.zeros(0, int)
    half = max(1, int(round(POP_WINDOW_S * fps / 2)))
    pad = np.pad(s, half, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1)
    med = np.median(windows, axis=-1)
    return np.flatnonzero((s > POP_RATIO * med) & (s > POP_MIN_SPEED))


def smoothness(joints: np.ndarray, fps: float = 60.0) -> dict[str, float]:
    """Pops per second, and the mean joint speed (m/s), acceleration (m/s^2) and jerk
    (m/s^3) of (T, J, 3) positions."""
    j = np.asarray(joints, np.float64)
    if len(j) < 4:
        return {"pops_per_s": 0.0, "speed": 0.0, "accel": 0.0, "jerk": 0.0, "seconds": 0.0}
    d1 = np.diff(j, axis=0)
    d2 = np.diff(d1, axis=0)
    d3 = np.diff(d2, axis=0)
    seconds = (len(j) - 1) / fps
    return {
        "pops_per_s": float(len(pop_frames(j, fps)) / seconds),
        "speed": float(np.linalg.norm(d1, axis=-1).mean() * fps),
        "accel": float(np.linalg.norm(d2, axis=-1).mean() * fps**2),
        "jerk": float(np.linalg.norm(d3, axis=-1).mean() * fps**3),
        "seconds": float(seconds),
    }


def smoothness_vs_real(
    takes: list[np.ndarray], real: list[np.ndarray], fps: float = 60.0
) -> dict[str, float]:
    """`smoothness` of generated takes (the mean over takes, weighted by length) beside
    real dance of the same style: pops per second, and speed, acceleration and jerk as
    ratios to the real dance's."""

    def pooled(clips: list[np.ndarray]) -> dict[str, float]:
        rows = [smoothness(c, fps) for c in clips if len(c) >= 4]
        w = np.array([r["seconds"] for r in rows])
        if not rows or w.sum() <= 0:
            return {"pops_per_s": 0.0, "speed": 0.0, "accel": 0.0, "jerk": 0.0}
        keys = [k for k in rows[0] if k != "seconds"]
        return {k: float(np.sum(np.array([r[k] for r in rows]) * w) / w.sum()) for k in keys}

    g, r = pooled(takes), pooled(real)
    out = {f"{k}": round(v, 3) for k, v in g.items()}
    out["pops_per_s_real"] = round(r["pops_per_s"], 3)
    for k in ("speed", "accel", "jerk"):
        out[f"{k}_real"] = round(r[k], 3)
        out[f"{k}_over_real"] = round(g[k] / max(r[k], 1e-9), 3)
    return out
