"""MIDI mapping files (TOML, configs/midi/): CCs bound to continuous parameters, notes to
actions. Errors name the file and line. `save_mapping` writes what `midi learn` bound."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from livedance.config import read_toml, user_config_dir, write_text_atomic
from livedance.control.params import ACTIONS, PARAMS
from livedance.errors import ConfigError

DEFAULT_MAPPING = Path(__file__).parent / "midi_maps" / "default.toml"


def user_mapping_path() -> Path:
    return user_config_dir() / "midi.toml"


def mapping_path(configured: str = "") -> Path:
    """The mapping in use: the configured file, else the one `midi learn` saved, else the
    built-in default."""
    if configured:
        return Path(configured)
    user = user_mapping_path()
    return user if user.is_file() else DEFAULT_MAPPING


CC_PARAMS = (
    "energy",
    "groove",
    "vigour",
    "latency_offset_ms",
    "stride",
    "orbit",
    "dimmer",
    "trail_length",
    "keystone_x",
    "keystone_y",
)


@dataclass
class CcBinding:
    cc: int
    param: str
    lo: float
    hi: float
    channel: int | None = None

    def value(self, v: int) -> float:
        x = self.lo + (self.hi - self.lo) * v / 127.0
        return round(x) if PARAMS[self.param].kind == "int" else x


@dataclass
class NoteBinding:
    note: int
    action: str
    channel: int | None = None


@dataclass
class Mapping:
    cc: list[CcBinding] = field(default_factory=list)
    note: list[NoteBinding] = field(default_factory=list)
    path: Path | None = None

    def find_cc(self, channel: int, cc: int) -> CcBinding | None:
        for b in self.cc:
            if b.cc == cc and (b.channel is None or b.channel == channel):
                return b
        return None

    def find_note(self, channel: int, note: int) -> NoteBinding | None:
        for b in self.note:
            if b.note == note and (b.channel is None or b.channel == channel):
                return b
        return None


def _entry_lines(text: str, table: str) -> list[int]:
    """1-based line of each [[table]] header, in order."""
    pat = re.compile(rf"^\s*\[\[\s*{table}\s*\]\]")
    return [i + 1 for i, line in enumerate(text.splitlines()) if pat.match(line)]


def _key_line(text: str, start: int, key: str) -> int:
    """1-based line of `key = ...` in the table whose header is on line `start`."""
    lines = text.splitlines()
    for i in range(start, len(lines)):
        if lines[i].lstrip().startswith("["):
            break
        if re.match(rf"^\s*{key}\s*=", lines[i]):
            return i + 1
    return start


def load_mapping(path: str | Path | None = None) -> Mapping:
    path = Path(path) if path else DEFAULT_MAPPING
    text, data = read_toml(path, "MIDI mapping")
    unknown = set(data) - {"cc", "note"}
    if unknown:
        raise ConfigError(
            f"{path}: unknown table(s) {', '.join(sorted(unknown))}; expected [[cc]] and [[note]]"
        )
    m = Mapping(path=path)
    for table, lines in (("cc", _entry_lines(text, "cc")), ("note", _entry_lines(text, "note"))):
        entries = data.get(table, [])
        if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
            raise ConfigError(
                f"{path}: '{table}' must be [[{table}]] tables (got {str(entries)[:40]})"
            )
        for k, e in enumerate(entries):
            start = lines[k] if k < len(lines) else 1

            def bad(key: str, why: str, _start=start, _k=k, _table=table) -> ConfigError:
                line = _key_line(text, _start, key) if key else _start
                return ConfigError(f"{path}:{line}: [[{_table}]] entry {_k + 1}: {why}")

            allowed = (
                {"cc", "param", "min", "max", "channel"}
                if table == "cc"
                else {"note", "action", "channel"}
            )
            extra = set(e) - allowed
            if extra:
                raise bad(
                    sorted(extra)[0],
                    f"unknown key {sorted(extra)[0]!r}; keys: {', '.join(sorted(allowed))}",
                )
            num = e.get(table)
            if not isinstance(num, int) or isinstance(num, bool) or not 0 <= num <= 127:
                raise bad(table, f"{table} must be an integer 0-127, got {num!r}")
            ch = e.get("channel")
            if ch is not None and (not isinstance(ch, int) or not 0 <= ch <= 15):
                raise bad("channel", f"channel must be 0-15, got {ch!r}")
            if table == "cc":
                name = e.get("param")
                if name not in CC_PARAMS:
                    raise bad(
                        "param",
                        f"param {name!r} is not a continuous parameter; "
                        f"parameters: {', '.join(CC_PARAMS)}",
                    )
                p = PARAMS[name]
                lo, hi = e.get("min", p.lo), e.get("max", p.hi)
                for key, v in (("min", lo), ("max", hi)):
                    if (
                        isinstance(v, bool)
                        or not isinstance(v, (int, float))
                        or not p.lo <= v <= p.hi
                    ):
                        raise bad(key, f"{key} {v!r} is outside {name}'s range {p.lo:g}..{p.hi:g}")
                m.cc.append(CcBinding(num, name, float(lo), float(hi), ch))
            else:
                name = e.get("action")
                if name not in ACTIONS:
                    raise bad(
                        "action", f"action {name!r} is unknown; actions: {', '.join(ACTIONS)}"
                    )
                m.note.append(NoteBinding(num, name, ch))
    return m


def save_mapping(m: Mapping, path: str | Path) -> Path:
    path = Path(path)
    out = ["# livedance MIDI mapping (written by `livedance midi learn`)", ""]
    for b in m.cc:
        out += (
            ["[[cc]]", f"cc = {b.cc}", f'param = "{b.param}"', f"min = {b.lo!r}", f"max = {b.hi!r}"]
            + ([f"channel = {b.channel}"] if b.channel is not None else [])
            + [""]
        )
    for n in m.note:
        out += (
            ["[[note]]", f"note = {n.note}", f'action = "{n.action}"']
            + ([f"channel = {n.channel}"] if n.channel is not None else [])
            + [""]
        )
    return write_text_atomic(path, "\n".join(out))
