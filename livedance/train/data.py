"""Training data: (motion, music-feature) pairs and the windows FACT learns from.

Two layouts are read directly:
- AIST++: `DIR/motions/*.pkl` with music in `DIR/wav/` (or `DIR/music/`) named by the
  music id in the sequence name (gBR_sBM_cAll_d04_mBR0_ch01 -> mBR0.wav), and the
  cross-modal split lists in `DIR/splits/` (ignore list applied).
- paired folder: `DIR/NAME.npz` (livedance motion) next to `DIR/NAME.{wav,flac,ogg,mp3}`;
  a `DIR/splits/val.txt` list of names (optional) selects validation pairs.
- styles: a folder of paired folders, `DIR/STYLE/...` (e.g. `DIR/modern`, `DIR/salsa`):
  each subfolder's name is the style label of its pairs. AIST++ pairs are labelled by
  their genre (gBR -> break, ...).

Music features come from the streaming extractor run offline over the audio file, so the
model trains on the numbers it will see live. They are cached per audio file in the run.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.features.extractor import extract_features
from livedance.model.config import FactConfig
from livedance.model.window import audio_window
from livedance.motion.aistpp import load_aistpp_pkl, load_split, music_id
from livedance.motion.motion import SmplMotion
from livedance.motion.npzfile import load_npz

log = logging.getLogger(__name__)
AUDIO_EXTS = (".wav", ".flac", ".ogg", ".mp3")


@dataclass
class Pair:
    name: str
    motion: np.ndarray  # (T, 219) motion vectors at the model fps
    features: np.ndarray  # (offset + T, 35) music features at the same fps
    offset: int = 0  # feature frame of motion frame 0 (music before the dance starts)
    style: str = ""


def _features(audio: Path, cache: Path | None, sample_rate: int, fps: int) -> np.ndarray:
    if cache is not None:
        st = audio.stat()
        key = hashlib.sha1(
            f"{audio.resolve()}:{st.st_size}:{st.st_mtime_ns}:{sample_rate}:{fps}".encode()
        ).hexdigest()[:16]
        f = cache / f"{audio.stem}.{key}.npy"
        if f.exists():
            return np.load(f)
    feats = extract_features(audio, sample_rate, fps)
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
        np.save(f, feats)
    return feats


def _find_audio(folder: Path, stem: str) -> Path | None:
    for ext in AUDIO_EXTS:
        p = folder / f"{stem}{ext}"
        if p.exists():
            return p
    return None


AIST_GENRES = {
    "gBR": "break",
    "gPO": "pop",
    "gLO": "lock",
    "gMH": "middle_hiphop",
    "gLH": "la_hiphop",
    "gHO": "house",
    "gWA": "waack",
    "gKR": "krump",
    "gJS": "street_jazz",
    "gJB": "ballet_jazz",
}


def style_folders(data: Path) -> list[Path]:
    """The style subfolders of a folder of paired folders (none for a plain one)."""
    if (data / "motions").is_dir() or any(data.glob("*.npz")):
        return []
    return sorted(d for d in data.iterdir() if d.is_dir() and any(d.glob("*.npz")))


def load_pairs(
    data: str | Path, cfg: FactConfig, cache: Path | None = None, sample_rate: int = 48000
) -> tuple[list[Pair], list[Pair]]:
    """(train, val) pairs from an AIST++ folder, a paired folder, or a folder of style
    folders of pairs."""
    data = Path(data)
    if not data.is_dir():
        raise InputError(f"{data}: not a folder")
    subs = style_folders(data)
    if subs:
        train: list[Pair] = []
        val: list[Pair] = []
        for d in subs:
            t, v = _load_pairs(d, cfg, cache, sample_rate, style=d.name)
            train += t
            val += v
        return train, val
    return _load_pairs(data, cfg, cache, sample_rate)


def _load_pairs(
    data: Path, cfg: FactConfig, cache: Path | None, sample_rate: int, style: str = ""
) -> tuple[list[Pair], list[Pair]]:
    train: list[Pair] = []
    val: list[Pair] = []
    skipped: list[str] = []
    if (data / "motions").is_dir():  # AIST++
        music_dir = next((data / d for d in ("wav", "music") if (data / d).is_dir()), None)
        if music_dir is None:
            raise InputError(f"{data}: AIST++ layout needs the music in {data}/wav/")
        splits = data / "splits"
        names_train = load_split(splits, "crossmodal_train") if splits.is_dir() else None
        names_val = set(load_split(splits, "crossmodal_test")) if splits.is_dir() else set()
        files = sorted((data / "motions").glob("*.pkl"))
        for f in files:
            name = f.stem
            if names_train is not None and name not in names_train and name not in names_val:
                continue  # ignored (bad reconstruction) or in no split
            audio = _find_audio(music_dir, music_id(name))
            if audio is None:
                skipped.append(f"{name} (no music {music_id(name)})")
                continue
            pair = _make_pair(name, load_aistpp_pkl(f), audio, cfg, cache, sample_rate)
            pair.style = AIST_GENRES.get(name[:3], name[:3])
            (val if name in names_val else train).append(pair)
    else:
        val_names: set[str] = set()
        vfile = data / "splits" / "val.txt"
        if vfile.exists():
            val_names = {ln.strip() for ln in vfile.read_text().splitlines() if ln.strip()}
        for f in sorted(data.glob("*.npz")):
            audio = _find_audio(data, f.stem)
            if audio is None:
                skipped.append(f"{f.name} (no {f.stem}.wav/.flac/.ogg/.mp3 beside it)")
                continue
            with np.load(f) as d:
                offset_s = float(d["music_offset_s"]) if "music_offset_s" in d.files else 0.0
            pair = _make_pair(f.stem, load_npz(f), audio, cfg, cache, sample_rate, offset_s)
            pair.style = style
            (val if f.stem in val_names else train).append(pair)
    if skipped:
        log.warning("skipped %d motion files: %s", len(skipped), "; ".join(skipped[:5]))
    need = cfg.motion_frames + cfg.n_pred
    short = [p.name for p in train if len(p.motion) < need]
    train = [p for p in train if len(p.motion) >= need]
    val = [p for p in val if len(p.motion) >= need]
    if short:
        log.warning("%d pairs are shorter than %d frames and were left out", len(short), need)
    if not train:
        raise InputError(
            f"{data}: no usable (motion, music) pairs of at least {need} frames"
            + (f"; skipped: {'; '.join(skipped[:3])}" if skipped else "")
        )
    return train, val


def _make_pair(
    name: str,
    motion: SmplMotion,
    audio: Path,
    cfg: FactConfig,
    cache: Path | None,
    sample_rate: int,
    offset_s: float = 0.0,
) -> Pair:
    if abs(motion.fps - cfg.fps) > 1e-6:
        motion = motion.resample(cfg.fps)
    feats = _features(audio, cache, sample_rate, cfg.fps)
    offset = int(round(offset_s * cfg.fps))
    n = min(len(motion), len(feats) - offset)
    return Pair(name, motion.vector()[:n].astype(np.float32), feats[: offset + n], offset)


class WindowSampler:
    """Random training clips from a list of pairs: raw motion vectors long enough for a
    motion window, `rollout` model steps of `stride` frames and the n_pred targets, with
    the music window of each step and the pair's style index (`styles`). Clips are drawn
    in proportion to their length, each style's in all as often as another's with
    `balance_styles`."""

    def __init__(
        self,
        pairs: list[Pair],
        cfg: FactConfig,
        seed: int = 0,
        max_rollout: int = 0,
        stride: int | None = None,
        balance_styles: bool = False,
    ) -> None:
        self.pairs = pairs
        self.cfg = cfg
        self.rng = np.random.default_rng(seed)
        self.stride = stride or cfg.n_pred
        self.max_len = cfg.motion_frames + max_rollout * self.stride + cfg.n_pred
        w = np.array([len(p.motion) - self.max_len + 1 for p in pairs], dtype=np.float64)
        if not (w > 0).any():
            raise InputError(
                f"no pair is {self.max_len} frames long (motion window, "
                f"{max_rollout} rollout steps and the targets)"
            )
        w = np.maximum(w, 0)
        if balance_styles:  # every style as much as the others (2 min of modern, 15 of salsa)
            labels = np.array([p.style for p in pairs])
            for lab in set(labels):
                mass = w[labels == lab].sum()
                if mass > 0:
                    w[labels == lab] /= mass
        self.weights = w / w.sum()
        self.styles = list(cfg.styles)

    def batch(self, size: int, rollout: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(size, L, 219) raw motion (L = motion_frames + rollout * stride + n_pred),
        (size, rollout + 1, audio_frames, 35) raw music windows, (size,) style index."""
        cfg = self.cfg
        length = cfg.motion_frames + rollout * self.stride + cfg.n_pred
        m = np.empty((size, length, cfg.motion_dim), np.float32)
        a = np.empty((size, rollout + 1, cfg.audio_frames, cfg.audio_dim), np.float32)
        st = np.zeros(size, np.int64)
        which = self.rng.choice(len(self.pairs), size=size, p=self.weights)
        for i, k in enumerate(which):
            p = self.pairs[k]
            s = int(self.rng.integers(0, len(p.motion) - length + 1))
            m[i] = p.motion[s : s + length]
            for r in range(rollout + 1):
                cur = s + cfg.motion_frames - 1 + r * self.stride
                a[i, r] = audio_window(p.features, cur + p.offset, cfg)
            if self.styles:
                st[i] = self.styles.index(p.style)
        return m, a, st
