"""Vocabulary over minutes: does a dance keep changing, turn to the room, and do a crew's
dancers differ? (../shared/DESIGN.md, "Metrics": what the paper's metrics cannot see.)

Body poses are joint positions minus the pelvis, turned about +y so the hip line faces
one way: where the dancer stands and which way it faces are taken out, the shape stays.
- pose spread: the mean per-joint distance between body poses sampled every 0.5 s (all
  pairs), per take and per minute: a dancer that holds one posture scores low;
- window spread: the same between the mean poses of 5-s windows: does the dance change?
- facing sectors: of 8 compass sectors, those the dancer faces at least 2 % of the time;
- unlikeness: the mean per-joint distance between two dancers' body poses frame by frame;
- phrase contrast: how much more the dance changes across a phrase start than inside a
  phrase: the distance between the mean body poses of the 5-s windows either side of
  each phrase start, over the same between the 5-s windows either side of each phrase's
  middle (a dance that follows the music's phrases scores over 1).
Each compares with real dance measured the same way (`reference`).
"""

from __future__ import annotations

import numpy as np

FPS = 60
SAMPLE_S = 0.5
WINDOW_S = 5.0
SECTORS = 8
SECTOR_SHARE = 0.02
LEFT_HIP, RIGHT_HIP = 1, 2


def facing(j: np.ndarray) -> np.ndarray:
    """Yaw (radians about +y, 0 = facing +z) of joint positions (T, 24, 3): the hip
    line's perpendicular on the floor (SMPL: left hip at +x when facing +z)."""
    hips = j[:, LEFT_HIP] - j[:, RIGHT_HIP]
    # facing = up x hip line: (hz, 0, -hx) turned so a hip line along +x faces +z
    return np.arctan2(-hips[:, 2], hips[:, 0])


def body_poses(j: np.ndarray) -> np.ndarray:
    """(T, 24, 3) joint positions -> body poses: pelvis at the origin, facing +z."""
    yaw = facing(j)
    c, s = np.cos(yaw), np.sin(yaw)
    rel = j - j[:, :1]
    x, z = rel[..., 0], rel[..., 2]
    # turn by -yaw about y, so the facing (sin yaw, cos yaw) becomes +z
    out = rel.copy()
    out[..., 0] = c[:, None] * x - s[:, None] * z
    out[..., 2] = s[:, None] * x + c[:, None] * z
    return out


def _mean_pair_distance(p: np.ndarray) -> float:
    """Mean per-joint distance over all pairs of poses (N, 24, 3) (nan under 2)."""
    n = len(p)
    if n < 2:
        return float("nan")
    total = 0.0
    for i in range(0, n, 128):  # in blocks: 1500 poses would be a 1.2 GB difference array
        d = np.linalg.norm(p[i : i + 128, None] - p[None], axis=-1).mean(-1)  # (b, N)
        rows = np.arange(i, i + len(d))[:, None]
        total += float(d[np.arange(n)[None] > rows].sum())  # each pair once
    return total / (n * (n - 1) / 2)


def pose_spread(j: np.ndarray, fps: int = FPS) -> float:
    """Mean per-joint distance (m) between body poses sampled every 0.5 s."""
    return _mean_pair_distance(body_poses(j)[:: max(1, int(round(SAMPLE_S * fps)))])


def window_spread(j: np.ndarray, fps: int = FPS) -> float:
    """Mean per-joint distance (m) between the mean body poses of 5-s windows."""
    w = int(round(WINDOW_S * fps))
    b = body_poses(j)
    means = np.array([b[i : i + w].mean(0) for i in range(0, len(b) - w + 1, w)])
    return _mean_pair_distance(means) if len(means) else float("nan")


def facing_sectors(j: np.ndarray) -> int:
    """How many of 8 compass sectors the dancer faces at least 2 % of the time."""
    k = np.floor((facing(j) % (2 * np.pi)) / (2 * np.pi / SECTORS)).astype(int) % SECTORS
    share = np.bincount(k, minlength=SECTORS) / max(len(k), 1)
    return int((share >= SECTOR_SHARE).sum())


def unlikeness(a: np.ndarray, b: np.ndarray) -> float:
    """Mean per-joint distance (m) between two dancers' body poses, frame by frame."""
    n = min(len(a), len(b))
    return float(np.linalg.norm(body_poses(a[:n]) - body_poses(b[:n]), axis=-1).mean())


def reference(clips: list[np.ndarray], fps: int = FPS) -> dict:
    """Real dance measured as `variety` measures a take: the clips' body poses sampled
    together (every clip's 0.5-s samples, its 5-s windows, all its frames' facings), and
    the unlikeness of two different clips (every pair, over the shorter's length)."""
    step = max(1, int(round(SAMPLE_S * fps)))
    w = int(round(WINDOW_S * fps))
    samples = np.concatenate([body_poses(c)[::step] for c in clips])
    means = [body_poses(c)[i : i + w].mean(0) for c in clips for i in range(0, len(c) - w + 1, w)]
    pairs = [
        unlikeness(clips[i], clips[k]) for i in range(len(clips)) for k in range(i + 1, len(clips))
    ]
    return {
        "pose_spread_m": round(_mean_pair_distance(samples), 4),
        "window_spread_m": round(_mean_pair_distance(np.array(means)), 4) if means else None,
        "facing_sectors": facing_sectors(np.concatenate(clips)),
        "unlikeness_m": round(float(np.mean(pairs)), 4) if pairs else None,
    }


def variety(j: np.ndarray, ref: dict, fps: int = FPS) -> dict:
    """A take's variety (T, 24, 3) against `reference`'s figures: whole take, each
    minute, the 5-s windows and the facing sectors."""
    minute = 60 * fps
    per_min = [pose_spread(j[i : i + minute], fps) for i in range(0, len(j) - minute + 1, minute)]
    spread, wspread = pose_spread(j, fps), window_spread(j, fps)
    rs, rw = ref["pose_spread_m"], ref["window_spread_m"]
    return {
        "pose_spread_m": round(spread, 4),
        "pose_spread_over_real": round(spread / rs, 3),
        "pose_spread_per_minute_over_real": [round(s / rs, 3) for s in per_min],
        "window_spread_m": round(wspread, 4) if np.isfinite(wspread) else None,
        "window_spread_over_real": round(wspread / rw, 3) if rw and np.isfinite(wspread) else None,
        "facing_sectors": facing_sectors(j),
        "facing_sectors_real": ref["facing_sectors"],
    }


def crew_unlikeness(takes: list[np.ndarray], ref: dict) -> dict:
    """How unlike each other a crew's dancers are (each pair), against two real clips."""
    pairs = {
        f"{i + 1}-{k + 1}": unlikeness(takes[i], takes[k])
        for i in range(len(takes))
        for k in range(i + 1, len(takes))
    }
    real = ref["unlikeness_m"]
    vals = list(pairs.values())
    return {
        "pairs_m": {k: round(v, 4) for k, v in pairs.items()},
        "real_clips_m": real,
        "most_alike_over_real": round(min(vals) / real, 3) if vals and real else None,
        "mean_over_real": round(float(np.mean(vals)) / real, 3) if vals and real else None,
    }


def _halves(j: np.ndarray, at: int, n: int) -> float | None:
    """Per-joint distance between the mean body poses of the n frames before and after
    frame `at` (None where either runs off the take)."""
    if at - n < 0 or at + n > len(j):
        return None
    a, b = body_poses(j[at - n : at]).mean(0), body_poses(j[at : at + n]).mean(0)
    return float(np.linalg.norm(a - b, axis=-1).mean())


def phrase_contrast(j: np.ndarray, starts: list[int], fps: int = FPS) -> dict:
    """Change across phrase starts (frames `starts`, in the take's frames) against change
    inside phrases (at the middle between consecutive starts), 5-s windows either side."""
    n = int(WINDOW_S * fps)
    starts = sorted(int(s) for s in starts)
    across = [d for s in starts if (d := _halves(j, s, n)) is not None]
    mids = [(a + b) // 2 for a, b in zip(starts[:-1], starts[1:], strict=True)]
    inside = [d for m in mids if (d := _halves(j, m, n)) is not None]
    ratio = (
        float(np.mean(across) / max(np.mean(inside), 1e-9)) if across and inside else float("nan")
    )
    return {
        "phrase_starts": len(across),
        "across_phrase_m": round(float(np.mean(across)), 4) if across else None,
        "inside_phrase_m": round(float(np.mean(inside)), 4) if inside else None,
        "phrase_contrast": round(ratio, 3),
    }
