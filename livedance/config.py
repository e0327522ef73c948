"""Typed configuration: dataclasses per section, loaded from TOML and validated.

The dataclass defaults are the built-in configuration (configs/default.toml spells out the
same values, and a test keeps the two equal). Each field's metadata may hold `range`
(inclusive numeric bounds), `choices` and `help`. Loading rejects unknown keys, wrong
types and out-of-range values with a message naming the file, the key and what was
expected. `apply_overrides` applies `section.key=value` strings (from CLI flags) with the
same checks.
"""

from __future__ import annotations

import dataclasses
import os
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from livedance.errors import ConfigError


def user_config_dir() -> Path:
    """$XDG_CONFIG_HOME/livedance (default ~/.config/livedance): what livedance saves for
    the user (stage calibration, learned MIDI bindings)."""
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return Path(base) / "livedance"


def write_text_atomic(path: Path, text: str) -> Path:
    """Write via a temporary file and rename: a crash never leaves half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


# The corner-pin warp that changes nothing: bottom-left, bottom-right, top-right, top-left.
IDENTITY_KEYSTONE = (0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0)


def _f(
    default: Any,
    help: str,
    range: tuple[float, float] | None = None,
    choices: tuple[str, ...] | None = None,
    auto: Any = None,
) -> Any:
    # auto: the value the string "auto" stands for (a numeric setting that can self-tune)
    meta = {"help": help, "range": range, "choices": choices, "auto": auto}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class AudioConfig:
    source: str = _f("demo", "where audio comes from", choices=("device", "file", "demo"))
    device: str = _f("", "input device: name substring or index; empty = system default")
    file: str = _f("", 'audio file for source = "file"')
    sample_rate: int = _f(48000, "engine sample rate (Hz)", range=(16000, 192000))
    block_size: int = _f(256, "audio callback block size (frames)", range=(16, 8192))
    channels: list[int] = _f(
        [], "input channels to mix to mono (1-based); empty = all", range=(1, 1024)
    )
    realtime: bool = _f(True, "pace file sources by the audio clock (false = as fast as possible)")


@dataclass
class FeaturesConfig:
    fps: int = _f(
        60,
        "feature frames per second (hop = sample_rate / fps); the engine's "
        "frame clock and pose rate too",
        range=(10, 240),
    )
    tempo_min_bpm: float = _f(70.0, "slowest tempo the beat tracker reports", range=(30, 300))
    tempo_max_bpm: float = _f(180.0, "fastest tempo the beat tracker reports", range=(30, 300))


@dataclass
class ModelConfig:
    path: str = _f("", "ONNX model file; empty = the model shipped with livedance")
    provider: str = _f(
        "auto",
        "onnxruntime execution provider; auto = a GPU where the "
        "installed onnxruntime has one, else the CPU",
        choices=("auto", "cpu", "cuda", "coreml", "directml"),
    )
    stride: int = _f(
        0,
        "predicted frames kept per model step (1 = the paper's loop); 0 or "
        '"auto" = self-tuning: the smallest this machine affords',
        range=(0, 20),
        auto=0,
    )
    stride_min: int = _f(
        2,
        "smallest stride the self-tuning picks (the shipped model's forecasts continue "
        "the dance, so a small stride dances as lively as a large one)",
        range=(1, 20),
    )
    seed_motion: str = _f("", "named seed motion; empty = the default one")
    style: str = _f(
        "", "dance style of a styled model (livedance info MODEL lists them); empty = its first"
    )
    threads: int = _f(
        1, "onnxruntime intra-op threads for the live engine (0 = all cores)", range=(0, 256)
    )
    spin: bool = _f(
        False, "let onnxruntime's threads spin between steps (faster steps, a core burnt)"
    )
    process: bool = _f(
        True,
        "run the model step in a process of its own (its own interpreter lock; a crash "
        "there is restarted while the show holds the pose)",
    )


@dataclass
class EngineConfig:
    latency_offset_ms: float = _f(
        0.0, "signed user latency offset added to the measured one", range=(-1000, 1000)
    )
    energy: float = _f(1.0, "motion energy scale", range=(0, 2))
    beat_sync: bool = _f(
        True, "play the dance at 0.75-1.35x so its kinematic beats land on the music's beats"
    )
    groove: float = _f(
        0.4,
        "beat accent: the dance slows into each beat and hurries between "
        "(rate x 1 -/+ groove), every other beat above 145 BPM; 0 = the "
        "model's own timing",
        range=(0.0, 0.8),
    )
    vigour: float = _f(
        2.0,
        "how lively the dance is asked to be, for a model with a vigour input (a standard "
        "score over its training windows: 0 typical, 1 livelier than five in six; a model "
        "with several hypotheses plays the one nearest it); a model without one ignores it",
        range=(-2.0, 3.0),
    )
    variation: float = _f(
        1.0,
        "each phrase the vigour asked moves by a new seeded draw within +-this, held "
        "through the phrase: a model with several hypotheses dances another of its "
        "futures each phrase instead of always the one nearest the vigour; 0 = off",
        range=(0.0, 3.0),
    )
    variation_bars: int = _f(
        8,
        "bars in a phrase: the phrase tracker counts them from the last section change "
        "(and the bars are counted alone while a MIDI clock, taps or Link give the tempo)",
        range=(1, 64),
    )
    phrase_changes: str = _f(
        "every",
        "when the dance changes its material (a new variation): every phrase, every "
        "other one, or at section changes only",
        choices=("every", "every_other", "sections"),
    )
    section_reseed: bool = _f(
        True,
        "at a section change (a breakdown, a drop, a new track) the dancer also starts a "
        "new seed move, crossfaded",
    )
    crossfade_frames: int = _f(
        8,
        "each model step's forecast takes over from the pose being shown when it lands "
        "(pose and velocity matched, a C1 cubic) within this many frames, whatever the "
        "stride; shorter: livelier and jerkier, longer: smoother and calmer; 0 = "
        "across the whole forecast",
        range=(0, 60),
    )
    forecast_smoothing: int = _f(
        1,
        "passes of a [1, 2, 1] filter along time over each forecast before it is shown "
        "(the model's frames tremble about their path); 0 = as predicted",
        range=(0, 8),
    )
    stage_radius_m: float = _f(
        1.0,
        "stage leash: ease the dancer back when the root leaves this circle (m); 0 = off",
        range=(0.0, 100.0),
    )
    realtime_priority: bool = _f(
        True, "run the output tick at a real-time priority (SCHED_FIFO) where the system allows it"
    )
    tick_spin_ms: float = _f(
        1.5, "wait out the last part of each tick period awake (ms)", range=(0.0, 10.0)
    )


@dataclass
class OutputConfig:
    smoothing: str = _f(
        "none",
        "pose smoothing before every output (OSC, window, recording): none or one_euro",
        choices=("none", "one_euro"),
    )
    min_cutoff: float = _f(
        1.0, "One Euro: cutoff (Hz) on slow motion; lower = smoother, more lag", range=(0.01, 60.0)
    )
    beta: float = _f(
        0.05,
        "One Euro: how fast the cutoff rises with speed (less lag on fast moves)",
        range=(0.0, 100.0),
    )


@dataclass
class OscConfig:
    targets: list[str] = _f(["127.0.0.1:9000"], "OSC targets as host:port[:profile]")
    profile: str = _f(
        "core",
        "default profile for targets that name none",
        choices=("core", "td", "packed", "vmc"),
    )
    control_port: int = _f(
        9001, "UDP port for /livedance/ctl/... messages; 0 = off", range=(0, 65535)
    )
    control_host: str = _f(
        "127.0.0.1",
        "address the control port listens on (0.0.0.0 = all interfaces: an explicit choice)",
    )
    control_allow: list[str] = _f([], "sender addresses allowed to control; empty = any")


@dataclass
class RenderConfig:
    window: bool = _f(True, "open the projection window when a display exists")
    monitor: str = _f("", "monitor for fullscreen: index or name substring; empty = primary")
    fullscreen: bool = _f(False, "fullscreen on the chosen monitor")
    width: int = _f(1280, "window width (pixels)", range=(64, 16384))
    height: int = _f(720, "window height (pixels)", range=(64, 16384))
    theme: str = _f("neon", "colour theme", choices=("neon", "white", "fire", "ice", "mono"))
    camera: str = _f("front", "camera preset", choices=("front", "three_quarter", "orbit", "top"))
    avatar: str = _f(
        "mannequin",
        "the dancer: mannequin, mannequin-female, capsules, or a .glb/.gltf/.vrm file",
    )
    beat_accents: bool = _f(True, "flash/pulse on beats")
    trail_length: int = _f(0, "motion trail length (frames); 0 = off", range=(0, 600))
    hud: bool = _f(False, "show fps / bpm / latency / level")
    dimmer: float = _f(1.0, "master dimmer", range=(0.0, 1.0))
    msaa: int = _f(
        -1, "MSAA samples: -1 auto (4 on a GPU, 0 on a software renderer)", range=(-1, 16)
    )
    shader_dir: str = _f("", "dev mode: load shaders from this folder and hot-reload them")
    max_fps: float = _f(
        0.0,
        "window frame cap (FPS); 0 = the display's refresh rate. The "
        "window draws less often while the engine is short of CPU",
        range=(0.0, 1000.0),
    )
    scale: float = _f(
        0.0,
        "render scale: 0 = auto (min_scale..1 from the measured frame "
        "time, upscaled to the window); else fixed",
        range=(0.0, 1.0),
    )
    min_scale: float = _f(0.5, "the lowest render scale auto may pick", range=(0.125, 1.0))
    keystone: list[float] = _f(
        list(IDENTITY_KEYSTONE), "corner-pin warp: x,y of the four corners (normalised)"
    )


@dataclass
class MidiConfig:
    input: str = _f("", "MIDI input port: name substring; empty = no MIDI")
    mapping: str = _f(
        "",
        "MIDI mapping file; empty = ~/.config/livedance/midi.toml if "
        "`midi learn` wrote one, else the built-in configs/midi/default.toml",
    )
    clock: bool = _f(
        False, 'follow MIDI clock for tempo and phase (the same as [tempo] source = "midi")'
    )
    api: str = _f(
        "",
        "rtmidi API: empty = the platform default; UNIX_JACK, LINUX_ALSA, MACOSX_CORE, WINDOWS_MM",
    )


@dataclass
class TempoConfig:
    source: str = _f(
        "tracker",
        "beat phase and tempo for beat sync, /livedance/beat and the "
        "HUD: the audio tracker, an Ableton Link session (the tracker while no "
        "peer is there) or MIDI clock on [midi] input; the model always hears "
        "the audio",
        choices=("tracker", "link", "midi"),
    )
    link_publish: bool = _f(False, "with Link: lead the session's tempo from the tracker")
    link_quantum: int = _f(4, "with Link: beats per bar of the session's phase", range=(1, 16))


@dataclass
class RecordConfig:
    dir: str = _f("", "folder for rehearsal takes (DIR/take-NNN); empty = no recorder")
    audio: bool = _f(True, "record the input audio")
    autostart: bool = _f(True, "start recording with the show (else on a MIDI/OSC action)")


FORMATIONS = ("line", "arc", "v", "circle", "facing")
ROLES = ("unison", "canon", "free")
MAX_DANCERS = 8


@dataclass
class DancerConfig:
    """One dancer of a crew ([crew.dancer.K], K = 1..dancers): each setting is relative
    to the show's, so a dancer with no table dances as the show says."""

    style: str = _f("", "dance style; empty = the show's ([model] style)")
    seed: str = _f("", "named seed motion; empty = one of its own (the seeds in turn)")
    vigour: float = _f(
        0.0, "added to the show's vigour (and to [crew] spread's share)", range=(-4.0, 4.0)
    )
    energy: float = _f(1.0, "times the show's energy", range=(0.0, 2.0))
    avatar: str = _f("", "avatar in the window; empty = the show's ([render] avatar)")


@dataclass
class CrewConfig:
    dancers: int = _f(1, "dancers on stage (1 = a solo show)", range=(1, MAX_DANCERS))
    role: str = _f(
        "free",
        "unison: all dance one forecast; canon: each canon_beats after the one before; "
        "free: each its own forecast (one batched model step for all)",
        choices=ROLES,
    )
    formation: str = _f("line", "where the dancers stand", choices=FORMATIONS)
    spacing_m: float = _f(1.8, "distance between neighbours in a formation (m)", range=(1.4, 5.0))
    move_bars: float = _f(
        2.0, "bars a formation change takes (the dancers walk to their places)", range=(0.5, 8.0)
    )
    canon_beats: float = _f(1.0, "canon: beats between one dancer and the next", range=(0.25, 8.0))
    spread: float = _f(
        0.6,
        "free: the dancers' vigour spread about the show's (dancer K asks for a different "
        "vigour, so a model with several hypotheses dances each its own way)",
        range=(0.0, 3.0),
    )
    stage_radius_m: float = _f(
        0.45,
        "each dancer's own leash about its place in the formation (m): neighbours then "
        "never meet (pelvises stay >= 0.6 m apart)",
        range=(0.1, 2.0),
    )
    dancer: dict[str, DancerConfig] = field(
        default_factory=dict,
        metadata={"help": "[crew.dancer.K] tables: each dancer's own settings"},
    )

    def of(self, k: int) -> DancerConfig:
        """Dancer k's settings (1-based): its table, or the show's defaults."""
        return self.dancer.get(str(k), DancerConfig())


@dataclass
class Config:
    audio: AudioConfig = field(default_factory=AudioConfig)
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    engine: EngineConfig = field(default_factory=EngineConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    osc: OscConfig = field(default_factory=OscConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    midi: MidiConfig = field(default_factory=MidiConfig)
    tempo: TempoConfig = field(default_factory=TempoConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    crew: CrewConfig = field(default_factory=CrewConfig)

    def validate(self, where: str = "config") -> None:
        """Checks that span keys (each value alone was checked on load)."""
        f = self.features
        if f.tempo_min_bpm * 2 > f.tempo_max_bpm:
            raise ConfigError(
                f"{where}: [features] tempo_min_bpm ({f.tempo_min_bpm}) must be "
                f"at most half of tempo_max_bpm ({f.tempo_max_bpm}) so that "
                "half/double-time folding always finds a tempo in range"
            )
        if self.audio.sample_rate % f.fps:
            raise ConfigError(
                f"{where}: [audio] sample_rate ({self.audio.sample_rate}) must be "
                f"a multiple of [features] fps ({f.fps}): the hop is a whole "
                "number of samples"
            )
        if self.tempo.source == "midi" and not self.midi.input:
            raise ConfigError(
                f'{where}: [tempo] source = "midi" needs a MIDI port: set [midi] input'
            )
        if self.tempo.source == "link" and self.midi.clock:
            raise ConfigError(
                f'{where}: [tempo] source = "link" and [midi] clock = true '
                "both claim the tempo: choose one"
            )
        for k in self.crew.dancer:
            if int(k) > self.crew.dancers:
                raise ConfigError(
                    f"{where}: [crew.dancer.{k}]: the crew has {self.crew.dancers} "
                    f"dancer{'s' if self.crew.dancers > 1 else ''} ([crew] dancers)"
                )
        if len(self.render.keystone) != 8:
            raise ConfigError(
                f"{where}: [render] keystone: expected 8 numbers (4 corners), "
                f"got {len(self.render.keystone)}"
            )


def _describe(tp: Any, meta: Mapping[str, Any]) -> str:
    names = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}
    origin = typing.get_origin(tp)
    if origin is list:
        (inner,) = typing.get_args(tp)
        desc = f"a list of {names[inner].split(' ', 1)[1]}s"
    else:
        desc = names[tp]
    if meta.get("range"):
        lo, hi = meta["range"]
        desc += f" from {lo:g} to {hi:g}"
    if meta.get("choices"):
        desc = "one of " + ", ".join(f'"{c}"' for c in meta["choices"])
    return desc


def _check_scalar(value: Any, tp: type) -> Any:
    """Return the value coerced to `tp`, or raise TypeError."""
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif tp is str:
        if isinstance(value, str):
            return value
    raise TypeError


def _shown(value: Any, limit: int = 60) -> str:
    """A value as an error message shows it: its repr, cut short (a 5,000-character
    string or a deep list in a config is named, not printed)."""
    try:
        r = repr(value)
    except RecursionError:
        r = type(value).__name__
    return r if len(r) <= limit else f"{r[:limit]}... ({len(r)} characters)"


def _convert(value: Any, tp: Any, meta: Mapping[str, Any], where: str) -> Any:
    if meta.get("auto") is not None and value == "auto":
        return meta["auto"]
    origin = typing.get_origin(tp)
    try:
        if origin is list:
            (inner,) = typing.get_args(tp)
            if not isinstance(value, list):
                raise TypeError
            out = [_check_scalar(v, inner) for v in value]
            items = out
        else:
            out = _check_scalar(value, tp)
            items = [out]
    except TypeError:
        raise ConfigError(f"{where}: expected {_describe(tp, meta)}, got {_shown(value)}") from None
    for v in items:
        rng = meta.get("range")
        if rng and not (rng[0] <= v <= rng[1]):
            raise ConfigError(f"{where}: expected {_describe(tp, meta)}, got {_shown(v)}")
        choices = meta.get("choices")
        if choices and v not in choices:
            raise ConfigError(f"{where}: expected {_describe(tp, meta)}, got {_shown(v)}")
    return out


def _section_types() -> dict[str, type]:
    hints = typing.get_type_hints(Config)
    return {f.name: hints[f.name] for f in dataclasses.fields(Config)}


# Keys that were removed, and what replaced them: an old config gets told, not just "unknown".
REMOVED = {
    ("engine", "fps"): "the engine runs at [features] fps (one clock for features and poses)",
    ("features", "window_frames"): "the music window is the model's own (its "
    "metadata), not a setting",
}


def _apply_table(cfg: Config, data: dict[str, Any], where: str) -> None:
    sections = _section_types()
    for name, table in data.items():
        if name not in sections:
            raise ConfigError(
                f"{where}: unknown section [{name[:40]}]; sections are {', '.join(sections)}"
            )
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: [{name}] must be a table, got {_shown(table)}")
        section = getattr(cfg, name)
        if name == "crew" and "dancer" in table:
            table = dict(table)
            _apply_dancers(cfg.crew, table.pop("dancer"), where)
        _apply_fields(section, name, table, where)


def _apply_dancers(crew: CrewConfig, tables: Any, where: str) -> None:
    """[crew.dancer.K] tables (K = 1..MAX_DANCERS), each checked like a section."""
    if not isinstance(tables, dict):
        raise ConfigError(f"{where}: [crew] dancer must be tables [crew.dancer.K]")
    for k, table in tables.items():
        if not (isinstance(k, str) and k.isdigit() and 1 <= int(k) <= MAX_DANCERS):
            raise ConfigError(
                f"{where}: [crew.dancer.{str(k)[:20]}]: dancers are numbered 1 to {MAX_DANCERS}"
            )
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: [crew.dancer.{k}] must be a table, got {_shown(table)}")
        d = crew.dancer.setdefault(str(int(k)), DancerConfig())
        _apply_fields(d, f"crew.dancer.{int(k)}", table, where)


def _apply_fields(section: Any, name: str, table: dict[str, Any], where: str) -> None:
    hints = typing.get_type_hints(type(section))
    fields = {f.name: f for f in dataclasses.fields(section) if f.name != "dancer"}
    for key, value in table.items():
        if (name, key) in REMOVED:
            raise ConfigError(
                f"{where}: [{name}] {key} is no longer a setting: {REMOVED[name, key]}"
            )
        if key not in fields:
            raise ConfigError(
                f"{where}: [{name}] unknown key {_shown(key)}; keys are {', '.join(fields)}"
            )
        setattr(
            section,
            key,
            _convert(value, hints[key], fields[key].metadata, f"{where}: [{name}] {key}"),
        )


def read_toml(path: Path, what: str = "config file") -> tuple[str, dict[str, Any]]:
    """(text, table) of a TOML file, or a ConfigError naming the file and what is wrong:
    missing, unreadable, not UTF-8, not TOML, or nested too deep to parse."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such {what}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what} ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: {what} is not UTF-8 text (byte {exc.start})") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid TOML: nested too deeply") from None


def load_config(path: str | Path | None = None) -> Config:
    """The built-in defaults, updated by the TOML file at `path` if given."""
    cfg = Config()
    if path is None:
        return cfg
    path = Path(path)
    _, data = read_toml(path)
    _apply_table(cfg, data, str(path))
    cfg.validate(str(path))
    return cfg


def _parse_value(text: str) -> Any:
    """A command-line value as TOML (numbers, booleans, lists), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(cfg: Config, overrides: list[str], where: str = "command line") -> Config:
    """Apply `section.key=value` overrides, validated like the file."""
    for item in overrides:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ConfigError(f"{where}: override {item!r}: expected section.key=value")
        dotted, text = item.split("=", 1)
        section, key = dotted.strip().split(".", 1)
        value = _parse_value(text.strip())
        if section == "crew" and key.startswith("dancer."):  # crew.dancer.K.key=value
            parts = key.split(".")
            if len(parts) != 3:
                raise ConfigError(f"{where}: override {item!r}: expected crew.dancer.K.key=value")
            _apply_table(cfg, {"crew": {"dancer": {parts[1]: {parts[2]: value}}}}, where)
            continue
        _apply_table(cfg, {section: {key: value}}, where)
    cfg.validate(where)
    return cfg


def config_to_dict(cfg: Config) -> dict[str, dict[str, Any]]:
    return dataclasses.asdict(cfg)


def to_toml(cfg: Config) -> str:
    """Serialise a Config as commented TOML (the layout of configs/default.toml)."""
    out: list[str] = []
    for sec in dataclasses.fields(cfg):
        section = getattr(cfg, sec.name)
        out.append(f"[{sec.name}]")
        out += _toml_fields(section)
        out.append("")
        for k, d in sorted(getattr(section, "dancer", {}).items(), key=lambda kv: int(kv[0])):
            out += [f"[{sec.name}.dancer.{k}]", *_toml_fields(d), ""]
    return "\n".join(out)


def _toml_fields(section: Any) -> list[str]:
    out = []
    for f in dataclasses.fields(section):
        if f.name == "dancer":
            continue
        out.append(f"# {f.metadata['help']}")
        out.append(f"{f.name} = {_toml_value(getattr(section, f.name))}")
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


__all__ = ["Config", "load_config", "apply_overrides", "config_to_dict", "to_toml", "ConfigError"]
