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


def read_metadata(meta: dict[str, str], where: str) -> ModelInfo:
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
    try:
        cfg = FactConfig.from_dict(json.loads(meta["config"]), where)
        norm = {
            k: np.asarray(v, dtype=np.float32) for k, v in json.loads(meta["normalization"]).items()
        }
        extra = json.loads(meta.get("extra", "{}"))
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"{where}: damaged livedance metadata ({exc})") from None
    return ModelInfo(cfg, norm, version, extra)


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

    def set_style(self, name: str) -> None:
        """Condition the following steps on style `name` (one of `styles`)."""
        if not self.config.styles:
            raise InputError(f"{self.path}: this model has no styles (asked for {name!r})")
        if name not in self.config.styles:
            raise InputError(
                f"style {name!r}: {self.path.name} knows {', '.join(self.config.styles)}"
            )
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
        cfg = self.config
        if cfg.fps != fps or cfg.audio_dim != audio_dim:
            raise InputError(
                f"{self.path}: the model was trained on {cfg.audio_dim}-dim "
                f"features at {cfg.fps} fps; the engine makes {audio_dim}-dim "
                f"at {fps} fps"
            )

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
