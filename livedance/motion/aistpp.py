"""AIST++ motion files (`motions/*.pkl`) and the AIST++ cross-modal split lists.

An AIST++ motion pickle is a dict with `smpl_poses` (N, 72) axis-angle, `smpl_trans`
(N, 3), `smpl_scaling` (1,) and `smpl_loss`, at 60 FPS. The translation is in the
scaled SMPL frame: dividing it by `smpl_scaling` gives metres for the unit-scale body.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.motion.motion import SmplMotion

AISTPP_FPS = 60.0

# Only numpy array reconstruction may run while unpickling: a motion file is data, and
# pickle can otherwise execute arbitrary code.
_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.numeric", "_frombuffer"),
    ("builtins", "slice"),
    ("_codecs", "encode"),  # protocol-2 pickles (Python 2 era files) store bytes this way
}


class _DataUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):  # pickle API
        if (module, name) in _ALLOWED:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refusing to load {module}.{name} (not plain numpy data)")


def load_aistpp_pkl(path: str | Path) -> SmplMotion:
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = _DataUnpickler(fh).load()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (
        pickle.UnpicklingError,
        EOFError,
        ValueError,
        TypeError,
        AttributeError,
        IndexError,
        KeyError,
        ImportError,
    ) as exc:
        raise InputError(
            f"{path}: not a readable AIST++ motion pickle ({exc or 'truncated'})"
        ) from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a dict of arrays, found {type(data).__name__}")
    missing = [k for k in ("smpl_poses", "smpl_trans") if k not in data]
    if missing:
        raise InputError(
            f"{path}: missing key(s) {', '.join(missing)}; "
            f"found {', '.join(map(str, data)) or 'none'}"
        )
    scaling = np.asarray(data.get("smpl_scaling", [1.0]), dtype=np.float64).reshape(-1)
    if scaling.size != 1 or not np.isfinite(scaling[0]) or scaling[0] <= 0:
        raise InputError(f"{path}: smpl_scaling must be one positive number, got {scaling}")
    trans = np.asarray(data["smpl_trans"], dtype=np.float64) / scaling[0]
    return SmplMotion.from_axis_angle(data["smpl_poses"], trans, AISTPP_FPS, source=str(path))


def save_aistpp_pkl(motion: SmplMotion, path: str | Path, scaling: float = 1.0) -> None:
    """Write a motion in the exact AIST++ pickle layout (for tools that expect it)."""
    data = {
        "smpl_loss": np.float64(0.0),
        "smpl_poses": motion.poses,
        "smpl_scaling": np.array([scaling], dtype=np.float64),
        "smpl_trans": motion.trans * scaling,
    }
    with Path(path).open("wb") as fh:
        pickle.dump(data, fh, protocol=2)  # readable by the Python 2 era AIST++ tools


def _read_names(path: Path) -> list[str]:
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise InputError(f"{path}: cannot read split list ({exc.strerror})") from None
    return [ln.strip() for ln in lines if ln.strip() and not ln.startswith("#")]


def load_split(splits_dir: str | Path, split: str) -> list[str]:
    """Sequence names of an AIST++ split ("crossmodal_train", "crossmodal_test", ...),
    with the names in `ignore_list.txt` (bad reconstructions) removed."""
    splits_dir = Path(splits_dir)
    names = _read_names(splits_dir / f"{split}.txt")
    ignore_file = splits_dir / "ignore_list.txt"
    ignored = set(_read_names(ignore_file)) if ignore_file.exists() else set()
    return [n for n in names if n not in ignored]


def music_id(sequence_name: str) -> str:
    """The music piece of an AIST++ sequence name, e.g. gBR_sBM_cAll_d04_mBR0_ch01 -> mBR0."""
    for part in sequence_name.split("_"):
        if part.startswith("m") and len(part) == 4:
            return part
    raise InputError(f"{sequence_name!r} is not an AIST++ sequence name (no mXXN music id)")
