"""The show's controllable parameters and actions, validated in one place for every control
source (OSC control in, MIDI, the window's keys). A value is checked (type, range, choice)
before it touches the engine or the stage; a bad one raises ValueError saying why.

Parameters (continuous or chosen): energy, groove, vigour, latency_offset_ms, stride, freeze,
seed, style, camera, orbit, theme, avatar, dimmer, blackout, hud, trail_length, beat_accents,
keystone (8 floats) and keystone_x/keystone_y (the selected corner). Actions: reseed,
freeze_toggle, next_seed, prev_seed, next_style, prev_style, blackout_toggle, record_toggle,
record_start, record_stop, tap_tempo, tempo_auto (back to the audio tracker), next_camera,
next_theme, next_avatar, keystone_corner, next_formation, next_role. A crew's dancer K:
`set_dancer(K, name, value)` for style, seed, vigour and energy, and reseed.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from livedance.config import (
    FORMATIONS,
    ROLES,
    DancerConfig,
    EngineConfig,
    ModelConfig,
    OutputConfig,
    RenderConfig,
)
from livedance.render.avatar import AVATAR_CHOICES, is_avatar_spec
from livedance.render.camera import PRESETS
from livedance.render.keystone import check_corners
from livedance.render.themes import THEMES
from livedance.throttle import ThrottledLog

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Param:
    name: str
    kind: str  # float | int | bool | choice
    lo: float = 0.0
    hi: float = 1.0
    doc: str = ""


def setting(name: str, section: type, key: str | None = None) -> Param:
    """The live parameter `name` for the config setting `section.key` (its name when not
    given): kind, range and doc come from the config field, so the two cannot disagree."""
    f = {x.name: x for x in dataclasses.fields(section)}[key or name]
    kind = {"float": "float", "int": "int", "bool": "bool"}[str(f.type)]
    lo, hi = f.metadata.get("range") or (0.0, 1.0)
    return Param(name, kind, lo, hi, f.metadata.get("help", ""))


PARAMS: dict[str, Param] = {
    p.name: p
    for p in (
        setting("energy", EngineConfig),
        setting("groove", EngineConfig),
        setting("vigour", EngineConfig),
        setting("latency_offset_ms", EngineConfig),
        setting("stride", ModelConfig),
        Param("freeze", "bool", doc="hold the current pose"),
        Param("seed", "choice", doc="named seed motion (switching reseeds)"),
        Param("style", "choice", doc="dance style of a styled model (switching crossfades)"),
        Param("camera", "choice", doc="camera preset"),
        Param("orbit", "float", -math.pi, math.pi, "extra camera azimuth (radians)"),
        Param("theme", "choice", doc="colour theme"),
        Param("avatar", "choice", doc="the dancer: a built-in avatar, capsules or a file"),
        setting("dimmer", RenderConfig),
        Param("blackout", "bool", doc="black output"),
        Param("hud", "bool", doc="heads-up display"),
        setting("trail_length", RenderConfig),
        Param("beat_accents", "bool", doc="flash and ring on beats"),
        Param("keystone_x", "float", -1.0, 2.0, "x of the selected keystone corner"),
        Param("smoothing", "bool", doc="One Euro pose smoothing on/off"),
        setting("smoothing_min_cutoff", OutputConfig, "min_cutoff"),
        setting("smoothing_beta", OutputConfig, "beta"),
        Param("keystone_y", "float", -1.0, 2.0, "y of the selected keystone corner"),
        Param("formation", "choice", doc="the crew's formation (the dancers walk there)"),
        Param("role", "choice", doc="the crew's role: unison, canon or free"),
    )
}
# A crew's dancer K: /livedance/ctl/dancer/K/<name> (and the action reseed).
DANCER_PARAMS: dict[str, Param] = {
    "style": Param("style", "choice", doc="the dancer's style (empty: the show's)"),
    "seed": Param("seed", "choice", doc="the dancer's seed motion (switching reseeds)"),
    "vigour": setting("vigour", DancerConfig),
    "energy": setting("energy", DancerConfig),
}
ACTIONS = (
    "reseed",
    "next_phrase",
    "freeze_toggle",
    "next_seed",
    "prev_seed",
    "next_style",
    "prev_style",
    "blackout_toggle",
    "record_toggle",
    "record_start",
    "record_stop",
    "tap_tempo",
    "tempo_auto",
    "next_camera",
    "next_theme",
    "next_avatar",
    "keystone_corner",
    "next_formation",
    "next_role",
)


class ShowControl:
    """Applies validated parameter changes and actions to the engine's Controls and the
    stage's settings. `on_event(kind, name, value)` hears every applied change (the
    recorder logs them); `recorder` (start/stop/active) and `tempo` (tap(), a tap-tempo
    sink) are plugged in by the app when they exist."""

    def __init__(
        self,
        controls: Any,
        stage: Any = None,
        seeds: list[str] | None = None,
        max_stride: int = 20,
        styles: list[str] | None = None,
    ) -> None:
        self.controls = controls
        self.stage = stage  # StageSettings or None (headless)
        self.seeds = list(seeds or [])
        self.styles = list(styles or [])
        self.max_stride = max_stride
        self.cameras = list(PRESETS)
        self.themes = list(THEMES)
        self.recorder: Any = None
        self.tempo: Any = None
        self.crew: Any = None  # the engine's Crew (engine/crew.py) when dancers > 1
        self.keystone_corner = 0
        # Avatar files the show has danced (the config's, OSC's): next_avatar comes back
        # to them after the built-in ones.
        first = getattr(stage, "avatar", None)
        self.avatar_files: list[str] = [first] if first and first not in AVATAR_CHOICES else []
        self.on_event: Callable[[str, str, Any], None] | None = None
        self._taps: list[float] = []
        self._warn = ThrottledLog(log)  # a flood of one action warns once a second

    def _choices(self, name: str) -> list[str]:
        return {
            "seed": self.seeds,
            "style": self.styles,
            "camera": self.cameras,
            "theme": self.themes,
            "avatar": list(AVATAR_CHOICES),
            "formation": list(FORMATIONS),
            "role": list(ROLES),
        }[name]

    def check(self, name: str, value: Any) -> Any:
        """The value converted and checked, or ValueError naming the parameter."""
        p = PARAMS.get(name)
        if p is None:
            raise ValueError(f"unknown parameter {name!r}")
        if p.kind == "choice":
            if name == "avatar" and isinstance(value, str) and is_avatar_spec(value):
                return value  # a file is read (and refused, if it must be) by the stage
            if not isinstance(value, str) or value not in self._choices(name):
                raise ValueError(
                    f"{name}: {value!r} is not one of {', '.join(self._choices(name))}"
                )
            return value
        if (
            isinstance(value, (str, bytes))
            or not isinstance(value, (int, float))
            or not math.isfinite(float(value))
        ):
            raise ValueError(f"{name}: expected a number, got {value!r}")
        hi = self.max_stride if name == "stride" else p.hi
        if p.kind == "bool":
            if value not in (0, 1):
                raise ValueError(f"{name}: expected 0 or 1, got {value!r}")
            return bool(value)
        if p.kind == "int" and int(value) != value:
            raise ValueError(f"{name}: expected an integer, got {value!r}")
        if not p.lo <= value <= hi:
            raise ValueError(f"{name}: {value!r} is outside {p.lo:g}..{hi:g}")
        return int(value) if p.kind == "int" else float(value)

    def set(self, name: str, value: Any) -> Any:
        v = self.check(name, value)
        c, s = self.controls, self.stage
        if name in (
            "energy",
            "groove",
            "vigour",
            "latency_offset_ms",
            "stride",
            "freeze",
            "style",
            "smoothing",
            "smoothing_min_cutoff",
            "smoothing_beta",
        ):
            setattr(c, name, v)
        elif name == "seed":
            c.seed_name, c.reseed = v, True
        elif name in ("formation", "role"):
            crew = self._crew(name)
            if crew is not None:
                crew.set_formation(v) if name == "formation" else crew.set_role(v)
        elif s is None:
            log.debug("%s: no stage (headless), ignored", name)
        elif name == "avatar":
            if v not in AVATAR_CHOICES and v not in self.avatar_files:
                self.avatar_files = [*self.avatar_files, v][-16:]
            s.avatar = v
        elif name in ("keystone_x", "keystone_y"):
            k = list(s.keystone)
            k[2 * self.keystone_corner + (name == "keystone_y")] = v
            s.keystone = list(check_corners(k))
        else:
            setattr(s, name, v)
        self._event("param", name, v)
        return v

    def set_keystone(self, corners: Any) -> None:
        k = list(check_corners(corners))
        if self.stage is not None:
            self.stage.keystone = k
        self._event("param", "keystone", k)

    def action(self, name: str) -> None:
        c, s = self.controls, self.stage
        if name == "reseed":
            c.reseed = True
        elif name == "next_phrase":
            c.next_phrase = True
        elif name == "freeze_toggle":
            c.freeze = not c.freeze
        elif name in ("next_seed", "prev_seed"):
            if self.seeds:
                i = self.seeds.index(c.seed_name) if c.seed_name in self.seeds else 0
                i = (i + (1 if name == "next_seed" else -1)) % len(self.seeds)
                c.seed_name, c.reseed = self.seeds[i], True
        elif name in ("next_style", "prev_style"):
            if self.styles:
                i = self.styles.index(c.style) if c.style in self.styles else 0
                c.style = self.styles[(i + (1 if name == "next_style" else -1)) % len(self.styles)]
        elif name == "blackout_toggle":
            if s is not None:
                s.blackout = not s.blackout
        elif name == "next_avatar":
            if s is not None:
                cur = getattr(s, "avatar", "")
                options = [*AVATAR_CHOICES, *self.avatar_files]
                s.avatar = (
                    options[(options.index(cur) + 1) % len(options)]
                    if cur in options
                    else options[0]
                )
        elif name in ("next_camera", "next_theme"):
            if s is not None:
                attr, options = (
                    ("camera", self.cameras) if name == "next_camera" else ("theme", self.themes)
                )
                cur = getattr(s, attr)
                setattr(
                    s,
                    attr,
                    options[(options.index(cur) + 1) % len(options)]
                    if cur in options
                    else options[0],
                )
        elif name == "keystone_corner":
            self.keystone_corner = (self.keystone_corner + 1) % 4
        elif name in ("next_formation", "next_role"):
            crew = self._crew(name)
            if crew is not None:
                if name == "next_formation":
                    crew.next_formation()
                else:
                    crew.set_role(ROLES[(ROLES.index(crew.role) + 1) % len(ROLES)])
        elif name in ("record_toggle", "record_start", "record_stop"):
            r = self.recorder
            if r is None:
                self._warn(name, "%s: no recorder configured (give --record DIR)", name)
            elif name == "record_start" or (name == "record_toggle" and not r.active):
                r.start()
            else:
                r.stop()
        elif name == "tap_tempo":
            self._tap()
        elif name == "tempo_auto":
            if self.tempo is not None:
                self.tempo.release()
        else:
            raise ValueError(f"unknown action {name!r}; actions: {', '.join(ACTIONS)}")
        self._event("action", name, None)

    def _crew(self, name: str) -> Any:
        if self.crew is None:
            self._warn(name, "%s: a solo show has no crew (set [crew] dancers)", name)
        return self.crew

    def set_dancer(self, k: Any, name: str, value: Any = None) -> Any:
        """Dancer k's setting `name` (DANCER_PARAMS, or the action reseed), checked: an
        unknown name, a dancer out of range or a bad value raises ValueError."""
        if self.crew is None:
            raise ValueError(f"dancer {k!r}: a solo show has no crew (set [crew] dancers)")
        if isinstance(k, str) and k.isdigit():
            k = int(k)
        d = self.crew.dancer(k)
        if name == "reseed":
            if k == 1:
                self.controls.reseed = True
            else:
                d.reseed = True
            self._event("action", f"dancer/{k}/reseed", None)
            return None
        p = DANCER_PARAMS.get(name)
        if p is None:
            raise ValueError(
                f"dancer {k}: unknown setting {name!r}; settings: {', '.join(DANCER_PARAMS)}, "
                "reseed"
            )
        if p.kind == "choice":
            options = self.styles if name == "style" else self.seeds
            if not isinstance(value, str) or (value not in options and value != ""):
                raise ValueError(
                    f"dancer {k} {name}: {value!r} is not one of {', '.join(options)} "
                    "(or empty: the show's)"
                )
            v: Any = value
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"dancer {k} {name}: expected a number, got {value!r}")
            if not (math.isfinite(value) and p.lo <= value <= p.hi):
                raise ValueError(f"dancer {k} {name}: {value!r} is outside {p.lo:g}..{p.hi:g}")
            v = float(value)
        if name == "seed":
            if k == 1:
                self.controls.seed_name, self.controls.reseed = v, True
            else:
                d.seed_name, d.reseed = v, True
        else:
            setattr(d, name, v)
        self._event("param", f"dancer/{k}/{name}", v)
        return v

    def _tap(self) -> None:
        now = time.monotonic()
        if self._taps and now - self._taps[-1] > 2.0:
            self._taps.clear()  # a pause starts a new tap sequence
        self._taps.append(now)
        self._taps = self._taps[-8:]
        if len(self._taps) >= 2 and self.tempo is not None:
            iv = (self._taps[-1] - self._taps[0]) / (len(self._taps) - 1)
            self.tempo.tap(60.0 / iv, now)

    def _event(self, kind: str, name: str, value: Any) -> None:
        if self.on_event is not None:
            try:
                self.on_event(kind, name, value)
            except Exception:  # noqa: BLE001 - a listener failing never blocks control
                self._warn("listener", "control event listener failed", exc_info=True)
