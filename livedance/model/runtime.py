"""The live side of the model: an exported FACT ONNX file run by onnxruntime alone (no
torch). The graph takes raw motion vectors and raw 35-dim features and returns raw motion
vectors: normalisation is baked in at export; the metadata describes the model."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from livedance.errors import InputError, LivedanceError
from livedance.model.config import FactConfig
from livedance.motion.vector import MOTION_DIM

FORMAT_VERSION = 1
PROVIDERS = {
    "cpu": "CPUExecutionProvider",
    "cuda": "CUDAExecutionProvider",
    "coreml": "CoreMLExecutionProvider",
    "directml": "DmlExecutionProvider",
}
AUTO_ORDER = ("cuda", "directml", "coreml")  # tried in this order by provider = "auto"
log = logging.getLogger(__name__)


def choose_provider(wanted: str, available: list[str]) -> tuple[str, str | None]:
    """(provider name, a note for the user or None). "auto" takes the first accelerator
    the installed onnxruntime has, else the CPU, and says so."""
    if wanted != "auto":
        return wanted, None
    for name in AUTO_ORDER:
        if PROVIDERS[name] in available:
            return name, f"model runs on {name} ({PROVIDERS[name]})"
    return "cpu", (
        "model runs on the CPU: this onnxruntime has no GPU execution provider "
        "(install onnxruntime-gpu for CUDA)"
    )


@dataclass
class ModelInfo:
    config: FactConfig
    norm: dict[str, np.ndarray]  # motion_mean, motion_std, audio_mean, audio_std
    format_version: int
    extra: dict[str, Any]


# The longest window (motion, music or forecast) a model file may declare: a minute at
# 60 FPS. A window is allocated before the first step; a crafted file asks for millions.
MAX_WINDOW_FRAMES = 3600
NORM_KEYS = {
    "motion_mean": "motion_dim",
    "motion_std": "motion_dim",
    "audio_mean": "audio_dim",
    "audio_std": "audio_dim",
}


def _json_field(meta: dict[str, str], key: str, where: str, default: str | None = None) -> dict:
    """Metadata field `key` of a model file: a JSON object, or InputError naming it."""
    text = meta.get(key, default)
    if text is None:
        raise InputError(f"{where}: damaged livedance metadata (no {key!r} field)")
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        raise InputError(f"{where}: metadata {key!r} is not valid JSON") from None
    if not isinstance(value, dict):
        raise InputError(
            f"{where}: metadata {key!r} is a JSON {type(value).__name__}, expected an object"
        )
    return value


def _norm_array(key: str, value: Any, where: str) -> np.ndarray:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok |= isinstance(value, list) and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in value
    )
    arr = np.asarray(value, dtype=np.float32) if ok else None
    if arr is None or not np.isfinite(arr).all():
        raise InputError(
            f"{where}: metadata 'normalization' {key!r}: expected a finite number or a list "
            "of finite numbers"
        )
    return arr


def read_metadata(meta: dict[str, str], where: str) -> ModelInfo:
    """The livedance metadata of a model file, every field checked: InputError naming the
    file and the field for anything damaged, wrong-typed or out of range."""
    if "livedance_format" not in meta:
        raise InputError(f"{where}: not a livedance model (no livedance_format metadata)")
    try:
        version = int(meta["livedance_format"])
    except ValueError:
        raise InputError(
            f"{where}: livedance_format {meta['livedance_format']!r} is not a format number"
        ) from None
    if version > FORMAT_VERSION:
        raise InputError(
            f"{where}: model format {version} is newer than this livedance "
            f"reads ({FORMAT_VERSION}); upgrade livedance"
        )
    config = _json_field(meta, "config", where)
    try:
        cfg = FactConfig.from_dict(config, f"{where}: metadata 'config'")
    except ValueError as exc:  # ConfigError: a model file's, so bad input here
        raise InputError(str(exc)) from None
    except TypeError as exc:
        raise InputError(f"{where}: metadata 'config': {exc}") from None
    for key in ("motion_frames", "audio_frames", "n_pred"):
        if getattr(cfg, key) > MAX_WINDOW_FRAMES:
            raise InputError(
                f"{where}: metadata 'config' {key} = {getattr(cfg, key)}: at most "
                f"{MAX_WINDOW_FRAMES} frames"
            )
    if cfg.motion_dim != MOTION_DIM:
        raise InputError(
            f"{where}: metadata 'config' motion_dim = {cfg.motion_dim}: livedance plays "
            f"{MOTION_DIM}-dim SMPL motion vectors"
        )
    raw = _json_field(meta, "normalization", where)
    norm = {k: _norm_array(k, v, where) for k, v in raw.items()}
    for key, dim in NORM_KEYS.items():
        want = getattr(cfg, dim)
        if key not in norm or norm[key].shape != (want,):
            raise InputError(
                f"{where}: metadata 'normalization' {key!r}: expected {want} numbers "
                f"({dim}), got {'none' if key not in norm else norm[key].size}"
            )
    extra = _json_field(meta, "extra", where, default="{}")
    return ModelInfo(cfg, norm, version, extra)


def check_features(cfg: FactConfig, path: Path, fps: int, audio_dim: int = 35) -> None:
    """Refuse a model trained on other features than the engine makes."""
    if cfg.fps != fps or cfg.audio_dim != audio_dim:
        raise InputError(
            f"{path}: the model was trained on {cfg.audio_dim}-dim features at {cfg.fps} "
            f"fps; the engine makes {audio_dim}-dim at {fps} fps"
        )


class FactRuntime:
    """Runs one prediction step: seed motion window + music window -> n_pred frames."""

    def __init__(
        self,
        path: str | Path,
        provider: str = "cpu",
        threads: int = 1,
        spin: bool = False,
        check: bool = True,
    ) -> None:
        # threads/spin default to [model]'s defaults: one thread, no spinning (the live
        # engine's choice: the audio, tick and window threads need the other cores).
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.exists():
            raise InputError(f"{self.path}: no such model file")
        if provider not in PROVIDERS and provider != "auto":
            raise LivedanceError(
                f"execution provider {provider!r}: expected auto or one of {', '.join(PROVIDERS)}"
            )
        available = ort.get_available_providers()
        provider, note = choose_provider(provider, available)
        if note:
            log.info(note)
        self.provider_note = note
        if PROVIDERS[provider] not in available:
            raise LivedanceError(
                f"execution provider {provider!r} ({PROVIDERS[provider]}) is "
                f"not in this onnxruntime build; available: "
                f"{', '.join(available)}"
            )
        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        if threads:
            opts.intra_op_num_threads = threads
        # Spinning worker threads shave a few ms off a step but burn a core between steps,
        # which the live engine's tick, audio and window threads need (see docs/model.md).
        opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(
                str(self.path), opts, providers=[PROVIDERS[provider]]
            )
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own untyped errors
            raise InputError(f"{self.path}: not a loadable ONNX model ({exc})") from None
        self.info = read_metadata(self.session.get_modelmeta().custom_metadata_map, str(self.path))
        cfg = self.info.config
        shapes = {i.name: i.shape for i in self.session.get_inputs()}
        want = {"motion", "audio"} | ({"style"} if cfg.styles else set())
        want |= {"vigour"} if cfg.takes_vigour else set()
        if (
            set(shapes) != want
            or shapes["motion"][1:] != [cfg.motion_frames, cfg.motion_dim]
            or shapes["audio"][1:] != [cfg.audio_frames, cfg.audio_dim]
        ):
            raise InputError(
                f"{self.path}: inputs {shapes} do not match its config "
                f"(motion {cfg.motion_frames}x{cfg.motion_dim}, audio "
                f"{cfg.audio_frames}x{cfg.audio_dim})"
            )
        self.provider = provider
        # A graph whose audio batch is its own dim (not the motion's) takes a crew's one
        # music window as batch 1 and encodes it once; older files want it repeated.
        self._shared_audio = shapes["audio"][0] != shapes["motion"][0]
        self._style = np.zeros(1, np.int64) if cfg.styles else None
        self._vigour = np.zeros(1, np.float32) if cfg.takes_vigour else None
        if check:
            self._check_outputs()

    def _check_outputs(self) -> None:
        """One step on a standing rest pose and silence: the output must have the shape the
        metadata promises and be finite, or the file is refused here, not mid-show."""
        cfg = self.config
        rest = np.zeros((cfg.motion_frames, cfg.motion_dim), np.float32)
        rest[:, 1] = 0.92
        rest[:, 3:] = np.tile(np.eye(3, dtype=np.float32).reshape(-1), 24)
        try:
            out = self.predict(rest, np.zeros((cfg.audio_frames, cfg.audio_dim), np.float32))
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own untyped errors
            raise InputError(f"{self.path}: the model fails on a test step ({exc})") from None
        if out.shape != (cfg.n_pred, cfg.motion_dim):
            raise InputError(
                f"{self.path}: the model outputs {out.shape}, its metadata "
                f"promises ({cfg.n_pred}, {cfg.motion_dim})"
            )
        if not np.isfinite(out).all():
            raise InputError(
                f"{self.path}: the model outputs NaN or infinite values on a "
                "test step (a broken export or training run)"
            )

    @property
    def styles(self) -> list[str]:
        return list(self.config.styles)

    @property
    def style(self) -> str | None:
        return self.config.styles[int(self._style[0])] if self._style is not None else None

    @staticmethod
    def check_style(cfg: FactConfig, path: Path, name: str) -> None:
        """Refuse a style the model does not know, naming the ones it does."""
        if not cfg.styles:
            raise InputError(f"{path}: this model has no styles (asked for {name!r})")
        if name not in cfg.styles:
            raise InputError(f"style {name!r}: {path.name} knows {', '.join(cfg.styles)}")

    def set_style(self, name: str) -> None:
        """Condition the following steps on style `name` (one of `styles`)."""
        self.check_style(self.config, self.path, name)
        self._style = np.full(1, self.config.styles.index(name), np.int64)

    @property
    def vigour(self) -> float | None:
        """The vigour the model is asked for (None: a model without the input)."""
        return float(self._vigour[0]) if self._vigour is not None else None

    def set_vigour(self, z: float) -> None:
        """Ask the following steps for vigour `z` (standard score over the training
        windows: 0 typical, 1 livelier than five in six); ignored by a model without it."""
        if self._vigour is not None and np.isfinite(z):
            self._vigour = np.full(1, float(z), np.float32)

    @property
    def config(self) -> FactConfig:
        return self.info.config

    def check_features(self, fps: int, audio_dim: int = 35) -> None:
        check_features(self.config, self.path, fps, audio_dim)

    def close(self) -> None:
        """Nothing to give back (the session goes with the object); the same verb as
        ProcessRuntime's."""

    def predict(self, motion: np.ndarray, audio: np.ndarray) -> np.ndarray:
        """motion (B, motion_frames, 219) or (motion_frames, 219); audio likewise ->
        (B, n_pred, 219) or (n_pred, 219) raw motion vectors."""
        single = motion.ndim == 2
        m = np.ascontiguousarray(motion[None] if single else motion, dtype=np.float32)
        a = np.ascontiguousarray(audio[None] if single else audio, dtype=np.float32)
        feed = {"motion": m, "audio": a}
        if self._style is not None:
            feed["style"] = np.repeat(self._style, len(m))
        if self._vigour is not None:
            feed["vigour"] = np.repeat(self._vigour, len(m))
        out = self.session.run(["pred"], feed)[0]
        return out[0] if single else out

    def style_index(self, name: str | None) -> int:
        """The style input for `name` (None or "": the style set now)."""
        if not name:
            return int(self._style[0]) if self._style is not None else 0
        self.check_style(self.config, self.path, name)
        return self.config.styles.index(name)

    def predict_many(
        self,
        motion: np.ndarray,
        audio: np.ndarray,
        styles: list[str] | None = None,
        vigours: list[float] | None = None,
    ) -> np.ndarray:
        """A crew's step in one run: motion windows (B, motion_frames, 219), the one music
        window (audio_frames, 35) they all hear, a style and a vigour per row (None: the
        ones set now) -> (B, n_pred, 219)."""
        b = len(motion)
        m = np.ascontiguousarray(motion, dtype=np.float32)
        rows = 1 if self._shared_audio else b
        a = np.ascontiguousarray(np.broadcast_to(audio, (rows, *audio.shape)), dtype=np.float32)
        feed = {"motion": m, "audio": a}
        if self._style is not None:
            names = styles if styles is not None else [None] * b
            feed["style"] = np.array([self.style_index(n) for n in names], np.int64)
        if self._vigour is not None:
            v = vigours if vigours is not None else [float(self._vigour[0])] * b
            feed["vigour"] = np.asarray(v, np.float32)
        return self.session.run(["pred"], feed)[0]
