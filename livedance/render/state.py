"""The stage calibration that outlives a show: keystone corners and the chosen monitor,
saved to $XDG_CONFIG_HOME/livedance/stage.toml (default ~/.config) or a given file, and
laid over the config's [render] section at start."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import tomllib

from livedance.config import user_config_dir, write_text_atomic
from livedance.render.keystone import check_corners

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

log = logging.getLogger(__name__)


def state_path() -> Path:
    return user_config_dir() / "stage.toml"


def load_state(path: Path | None = None) -> dict:
    """{'keystone': [8 floats], 'monitor': str} as saved; a damaged file is reported and
    ignored (the show starts with the config's values), never fatal."""
    path = path or state_path()
    if not path.is_file():
        return {}
    try:
        data = tomllib.loads(path.read_text())
        out: dict[str, Any] = {}
        if "keystone" in data:
            out["keystone"] = list(check_corners(data["keystone"]))
        if "monitor" in data:
            out["monitor"] = str(data["monitor"])
        return out
    except (OSError, tomllib.TOMLDecodeError, ValueError, TypeError) as exc:
        log.warning("%s: ignoring saved stage calibration: %s", path, exc)
        return {}


def save_state(keystone, monitor: str, path: Path | None = None) -> Path:
    path = path or state_path()
    corners = ", ".join(f"{x:.5f}" for x in check_corners(keystone))
    text = (
        "# livedance stage calibration (written by the projection window)\n"
        f"keystone = [{corners}]\nmonitor = {monitor!r}\n"
    ).replace("'", '"')
    return write_text_atomic(path, text)
