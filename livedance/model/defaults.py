"""The model and seed motions that ship inside the package (livedance/data/), so
`livedance demo`, `run` and `render` dance out of the box with no download."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from livedance.errors import InputError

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


def load_seed(name: str | None = None) -> np.ndarray:
    """Named seed motion: (frames, 219) motion vectors at 60 FPS."""
    name = name or DEFAULT_SEED
    names = seed_names()
    if name not in names:
        raise InputError(f"no seed motion named {name!r}; seeds: {', '.join(names) or 'none'}")
    with np.load(SEEDS) as d:
        return d[name].astype(np.float32)
