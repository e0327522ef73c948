"""Kinematic beats of a motion (local minima of smoothed mean joint speed) and how well
one set of beats lands on another (BeatAlign, Li et al. 2021): used by pairing, beat
sync's tests and the metrics."""

from __future__ import annotations

import numpy as np


def _gaussian_smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    r = int(4 * sigma + 0.5)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    return np.convolve(np.pad(x, r, mode="reflect"), k, mode="valid")


def motion_beats(joints: np.ndarray, sigma: float = 5.0) -> np.ndarray:
    """Frame indices of kinematic beats: local minima of smoothed mean joint speed."""
    speed = np.linalg.norm(np.diff(joints, axis=0), axis=-1).mean(axis=1)
    s = _gaussian_smooth(speed, sigma)
    mins = np.flatnonzero((s[1:-1] < s[:-2]) & (s[1:-1] <= s[2:])) + 1
    return mins + 1  # speed[i] is between frames i and i+1


def beat_align(from_beats: np.ndarray, to_beats: np.ndarray, fps: float = 60.0) -> float:
    """Mean over `from_beats` of exp(-d^2 / (2 sigma^2)), d the distance (frames) to the
    nearest of `to_beats`, sigma = 3 frames at 60 FPS."""
    from_beats = np.asarray(from_beats, dtype=np.float64)
    to_beats = np.asarray(to_beats, dtype=np.float64)
    if len(from_beats) == 0 or len(to_beats) == 0:
        return 0.0
    sigma = 3.0 * fps / 60.0
    d = np.min(np.abs(from_beats[:, None] - to_beats[None, :]), axis=1)
    return float(np.mean(np.exp(-(d**2) / (2 * sigma**2))))
