"""Offline autoregressive generation, as in the paper: from a seed motion window, each
step predicts n_pred frames from the motion window and the music window; `stride` of
them are kept and appended (stride 1 is the paper's loop). Kept frames are projected
back onto rotations before they are fed back. Runs on the onnxruntime runtime."""

from __future__ import annotations

import numpy as np

from livedance.errors import InputError
from livedance.model.runtime import FactRuntime
from livedance.model.window import audio_window
from livedance.motion.skeleton import SMPL_SKELETON
from livedance.motion.vector import from_motion_vector, to_motion_vector


def neutral_seed(frames: int) -> np.ndarray:
    """A standing rest pose (pelvis at SMPL standing height) as seed motion vectors."""
    rest = SMPL_SKELETON.rest_positions()
    height = -min(rest[:, 1])  # feet on the floor
    trans = np.tile([0.0, height, 0.0], (frames, 1))
    rots = np.tile(np.eye(3), (frames, 24, 1, 1))
    return to_motion_vector(trans, rots).astype(np.float32)


def generate(
    runtime: FactRuntime,
    features: np.ndarray,
    seed: np.ndarray,
    frames: int,
    stride: int = 1,
    alignment: str | None = None,
) -> np.ndarray:
    """(frames, 219) motion vectors following `seed`, for the music `features` (T, 35):
    frame i of the output is music frame i (the seed occupies the frames before 0)."""
    cfg = runtime.config
    if not 1 <= stride <= cfg.n_pred:
        raise InputError(f"stride {stride}: expected 1..{cfg.n_pred} (frames per step)")
    if len(seed) < cfg.motion_frames:
        raise InputError(f"seed motion has {len(seed)} frames; the model needs {cfg.motion_frames}")
    if len(features) < 1:
        raise InputError("the music holds no feature frames")
    window = np.array(seed[-cfg.motion_frames :], dtype=np.float32)
    out = np.empty((frames, cfg.motion_dim), np.float32)
    n = 0
    while n < frames:
        # Predicting frame n: the current frame is n - 1 (the last seed frame at n = 0).
        music = audio_window(features, n - 1, cfg, alignment)
        pred = runtime.predict(window, music)[:stride]
        trans, rots = from_motion_vector(pred)
        pred = to_motion_vector(trans, rots).astype(np.float32)
        k = min(stride, frames - n)
        out[n : n + k] = pred[:k]
        window = np.concatenate([window[k:], pred[:k]])
        n += k
    return out
