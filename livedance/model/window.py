"""The alignment contract between motion and music: which music frames the model sees
when it predicts the next motion frame (shared by training, export, the runtime and the
engine)."""

from __future__ import annotations

import numpy as np

from livedance.model.config import FactConfig


def audio_window(
    features: np.ndarray, current: int, cfg: FactConfig, alignment: str | None = None
) -> np.ndarray:
    """The music window for predicting frame `current + 1`, edge-padded.

    causal: the audio_frames frames ending at `current` (what a live show has).
    paper: frames current+1-A/2 .. current+A/2 (A = audio_frames), as in the reference
    code, whose music window starts where the motion window starts: 2 s of future audio
    at the paper's sizes (offline only).
    """
    a = cfg.audio_frames
    if (alignment or cfg.alignment) == "causal":
        start = current - a + 1
    else:
        start = current + 1 - a // 2
    idx = np.clip(np.arange(start, start + a), 0, len(features) - 1)
    return features[idx]
