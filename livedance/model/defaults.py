"""The model and seed motions that ship inside the package (livedance/data/), so
`livedance demo`, `run` and `render` dance out of the box with no download."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.motion.vector import MOTION_DIM

DATA = Path(__file__).resolve().parents[1] / "data"
DEFAULT_MODEL = DATA / "default.onnx"
# The int8 copy is within the documented tolerance and about 1.7x faster: the live
# default. The fp32 file stays for reference and offline use (--model).
DEFAULT_MODEL_INT8 = DATA / "default.int8.onnx"
SEEDS = DATA / "seeds.npz"
DEFAULT_SEED = "cmu05_02"


def default_model_path() -> Path:
    if DEFAULT_MODEL_INT8.exists():
        return DEFAULT_MODEL_INT8
    if not DEFAULT_MODEL.exists():
        raise InputError(
            f"the default model {DEFAULT_MODEL} is missing from this install; "
            "give --model MODEL.onnx"
        )
    return DEFAULT_MODEL


def seed_names() -> list[str]:
    if not SEEDS.exists():
        return []
    with np.load(SEEDS) as d:
        return sorted(d.files)


def fit_seed(seed: np.ndarray, frames: int, what: str) -> tuple[np.ndarray, bool]:
    """A seed motion for a model whose motion window is `frames` long: (frames at least
    `frames` long, whether it was extended). A shorter seed is extended by holding its
    first pose before it (the window the model reads then starts standing); a seed that
    is not (T >= 1, 219) finite motion vectors is refused, naming `what`."""
    seed = np.asarray(seed)
    if seed.ndim != 2 or seed.shape[1] != MOTION_DIM or len(seed) < 1:
        raise InputError(
            f"{what}: expected (frames, {MOTION_DIM}) motion vectors, got shape {seed.shape}"
        )
    if not np.isfinite(seed).all():
        raise InputError(f"{what}: holds NaN or infinite values")
    if len(seed) >= frames:
        return seed, False
    hold = np.repeat(seed[:1], frames - len(seed), axis=0)
    return np.concatenate([hold, seed]).astype(seed.dtype, copy=False), True


def load_seed(name: str | None = None) -> np.ndarray:
    """Named seed motion: (frames, 219) motion vectors at 60 FPS."""
    name = name or DEFAULT_SEED
    names = seed_names()
    if name not in names:
        raise InputError(f"no seed motion named {name!r}; seeds: {', '.join(names) or 'none'}")
    with np.load(SEEDS) as d:
        return d[name].astype(np.float32)
