"""FACT model hyper-parameters (`configs/model/*.toml`), shared by training, export and
the runtime. Plain dataclasses: importing this module needs neither torch nor onnxruntime."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from livedance.errors import ConfigError

ALIGNMENTS = ("paper", "causal")
ATTENTION_SCALES = ("hidden", "head")
# Options of experiments that no shipped model used, removed (git history keeps them):
# older model files and runs still name them, at these values, which are what the model
# does now; any other value is refused.
REMOVED = {
    "canonical": False,
    "residual": False,
    "head_from": "first",
    "anchor": False,
    "anchor_root": True,
}


@dataclass
class FactConfig:
    name: str = "live"
    hidden: int = 256
    heads: int = 4
    audio_layers: int = 2
    motion_layers: int = 2
    cross_layers: int = 4
    ff: int = 1024
    motion_frames: int = 120  # seed motion window (frames)
    audio_frames: int = 240  # music window (frames)
    n_pred: int = 20  # future frames predicted per step
    motion_dim: int = 219
    audio_dim: int = 35
    dropout: float = 0.1
    # "hidden": logits / sqrt(hidden), as the reference code; "head": / sqrt(head_dim).
    attention_scale: str = "head"
    # "paper": music frames t-119..t+120 around the next frame (2 s of future audio,
    # offline only); "causal": the audio_frames frames ending at the current frame.
    alignment: str = "causal"
    fps: int = 60
    # Frames stacked into one token (motion, music and output): 2 runs the transformer at
    # 30 Hz on 60 Hz data (half the tokens, a quarter of the attention) and predicts two
    # frames per output token.
    frames_per_token: int = 1
    # Dance style labels the model is conditioned on (a learned embedding per label);
    # empty: no style input.
    styles: list = dataclasses.field(default_factory=list)
    # A vigour input: how much the predicted window moves (a standard score of its log
    # mean frame-to-frame change over the training windows; 0 = a typical window). Trained
    # with the real continuation's value, played with what the show asks for, so a model
    # running on its own calmer output is still asked for real dance's energy.
    vigour: bool = False
    # Hypotheses per step (winner-takes-all training): the head predicts this many futures
    # and the loss trains only the nearest to the real one (mostly), so each stays a sharp
    # dance instead of the average of the possible ones, which is a still one. The graph
    # plays the hypothesis whose vigour is nearest the one asked for (a vigour input).
    hypotheses: int = 1
    # The motion window in the dancer's own frame at its last input frame (standing at the
    # origin, facing +z) and the output as changes from that frame, turned back to the
    # world in the graph: forecasts start where the dancer is, a model that predicts no
    # change holds still, and the dance looks the same whichever way the dancer faces.
    relative: bool = False
    # ... with the root's height and rotation (in the dancer's frame: its tilt and its
    # turn since the last input frame) predicted as values rather than changes, the first
    # frame's offset from the last input frame fading out (fact.ROOT_FADE): the root's
    # errors do not add up from step to step.
    absolute_root: bool = False
    # ... and every dimension so (the joints' rotations too): the forecast starts where
    # the dancer is and fades into the network's own poses, which cannot drift away.
    absolute_pose: bool = False
    # A relative model's joints drawn toward the training windows' mean pose, by up to
    # this share of their offset from it at the forecast's last frame (a ramp from its
    # first): the errors of a model fed its own output cannot carry it away step after
    # step (without it the relative dancers crouched, folded and ran away within 5-20 s;
    # with 0.3 they stay upright for minutes). Baked into the graph; 0: none.
    pull: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, where: str = "model config") -> None:
        def bad(key: str, msg: str) -> ConfigError:
            return ConfigError(f"{where}: {key}: {msg}")

        for key in (
            "hidden",
            "heads",
            "ff",
            "motion_frames",
            "audio_frames",
            "n_pred",
            "motion_dim",
            "audio_dim",
            "fps",
            "hypotheses",
        ):
            v = getattr(self, key)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise bad(key, f"expected a positive integer, got {v!r}")
        for key in ("audio_layers", "motion_layers", "cross_layers"):
            v = getattr(self, key)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise bad(key, f"expected a non-negative integer, got {v!r}")
        if self.hidden % self.heads:
            raise bad("heads", f"{self.heads} does not divide hidden = {self.hidden}")
        if self.n_pred > self.motion_frames + self.audio_frames:
            raise bad("n_pred", "cannot exceed the number of tokens")
        if not (isinstance(self.dropout, (int, float)) and 0 <= self.dropout < 1):
            raise bad("dropout", f"expected a number in [0, 1), got {self.dropout!r}")
        if self.attention_scale not in ATTENTION_SCALES:
            raise bad(
                "attention_scale",
                f"expected one of {ATTENTION_SCALES}, got {self.attention_scale!r}",
            )
        k = self.frames_per_token
        if not isinstance(k, int) or isinstance(k, bool) or k < 1:
            raise bad("frames_per_token", f"expected a positive integer, got {k!r}")
        for key in ("motion_frames", "audio_frames", "n_pred"):
            if getattr(self, key) % k:
                raise bad(key, f"{getattr(self, key)} is not a multiple of frames_per_token = {k}")
        for key in ("vigour", "relative", "absolute_root", "absolute_pose"):
            if not isinstance(getattr(self, key), bool):
                raise bad(key, f"expected true or false, got {getattr(self, key)!r}")
        if not (
            isinstance(self.styles, list)
            and all(isinstance(x, str) and x for x in self.styles)
            and len(set(self.styles)) == len(self.styles)
        ):
            raise bad("styles", f"expected a list of distinct non-empty names, got {self.styles!r}")
        for key in ("absolute_root", "absolute_pose"):
            if getattr(self, key) and not self.relative:
                raise bad(key, "needs relative = true (the dancer's own frame)")
        if not (isinstance(self.pull, (int, float)) and 0.0 <= self.pull <= 1.0):
            raise bad("pull", f"expected a number in [0, 1], got {self.pull!r}")
        if self.pull and not self.relative:
            raise bad("pull", "needs relative = true (a model that predicts changes)")
        if self.alignment not in ALIGNMENTS:
            raise bad("alignment", f"expected one of {ALIGNMENTS}, got {self.alignment!r}")

    @property
    def head_dim(self) -> int:
        return self.hidden // self.heads

    @property
    def takes_vigour(self) -> bool:
        """Whether the model's graph has a vigour input (conditioning or the choice of
        hypothesis)."""
        return self.vigour or self.hypotheses > 1

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "model config") -> FactConfig:
        fields = {f.name for f in dataclasses.fields(cls)}
        for key, same in REMOVED.items():
            if key in data and data[key] != same:
                raise ConfigError(
                    f"{where}: {key} = {data[key]!r}: an experiment this release no longer "
                    f"plays (only {key} = {same!r}); use an older livedance for this model"
                )
        data = {k: v for k, v in data.items() if k not in REMOVED}
        unknown = sorted(set(data) - fields)
        if unknown:
            raise ConfigError(
                f"{where}: unknown key {unknown[0]!r}; keys are {', '.join(sorted(fields))}"
            )
        try:
            return cls(**data)
        except ConfigError as exc:
            raise ConfigError(str(exc).replace("model config", where, 1)) from None


def load_model_config(path: str | Path) -> FactConfig:
    """A model preset: a file path, or a preset name from configs/model/."""
    p = Path(path)
    if not p.exists() and not p.suffix:
        p = preset_dir() / f"{path}.toml"
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(
            f"{p}: no such model config (presets: {', '.join(preset_names())})"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    data = data.get("model", data)
    data.setdefault("name", p.stem)
    return FactConfig.from_dict(data, str(p))


def preset_dir() -> Path:
    # The presets ship inside the package (livedance/model/presets) so an installed
    # livedance finds them; configs/model/ in the repository holds the same files.
    return Path(__file__).resolve().parent / "presets"


def preset_names() -> list[str]:
    return sorted(p.stem for p in preset_dir().glob("*.toml"))
