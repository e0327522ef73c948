"""What the `livedance` command groups share: the config flags and how a command's config
is made (--config, then --set, then its own flags), the offscreen look flags, and where
a checkout keeps real motion and music for the benchmarks."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

from livedance.config import apply_overrides, load_config
from livedance.errors import ConfigError, UsageError
from livedance.render.keystone import check_corners


def add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config",
        metavar="FILE",
        help="TOML config file (the built-in defaults are configs/default.toml)",
    )
    p.add_argument(
        "--set",
        metavar="SECTION.KEY=VALUE",
        action="append",
        default=[],
        dest="overrides",
        help="override one config value (repeatable)",
    )


def add_look_args(p: argparse.ArgumentParser) -> None:
    """Offscreen renders (snapshot, render --video): camera, theme, image size."""
    p.add_argument("--camera", choices=("front", "three_quarter", "orbit", "top"))
    p.add_argument("--theme", help="colour theme (neon, white, fire, ice, mono)")
    p.add_argument(
        "--avatar",
        metavar="NAME|FILE",
        help="the dancer: mannequin, mannequin-female, capsules or a .glb/.gltf/.vrm file",
    )
    p.add_argument("--size", default="1280x720", metavar="WxH", help="image size")


def load_cli_config(args: argparse.Namespace, flag_overrides: Sequence[str] = ()):
    """Config from --config, then --set, then the subcommand's own flags (last wins)."""

    cfg = load_config(args.config)
    cfg = apply_overrides(cfg, list(args.overrides) + list(flag_overrides))
    try:  # the geometry too, not only the types: a bad keystone must fail here, not later
        check_corners(cfg.render.keystone)
    except ValueError as exc:
        raise ConfigError(f"{args.config or 'command line'}: [render] keystone: {exc}") from None
    return cfg


def rate_override(args: argparse.Namespace) -> list[str]:
    rate = getattr(args, "sample_rate", None)
    return [f"audio.sample_rate={rate}"] if rate else []


def default_data_dir() -> Path | None:
    """Real motion and music for the benchmarks when no folder is given: ../shared/data
    beside a checkout (the full set the published figures use), else the checkout's
    committed test copy (tests/data/shared: the same music and subject 05, 12 s of salsa);
    None for an installed package (then the command asks for the folder)."""
    checkout = Path(__file__).resolve().parents[2]
    for d in (checkout.parent / "shared" / "data", checkout / "tests" / "data" / "shared"):
        if (d / "music").is_dir() and (d / "motion").is_dir():
            return d
    return None


def step_latency_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--step-latency",
        metavar="auto|MS",
        default="auto",
        help="offline takes play with the show's timing: each forecast lands this long "
        "after it is asked for (auto: as the show plays here now, timed by a 12-s "
        "real-time take through its engine first: its stride and each step's delay; "
        "0: at once, as no show can)",
    )


def number(
    kind: type = float,
    lo: float | None = None,
    hi: float | None = None,
    above: float | None = None,
):
    """An argparse type: a finite number of `kind` (int or float), at least `lo` (or more
    than `above`) and at most `hi`. Anything else (nan, inf, 1e308 where it is out of
    range, text) is argparse's usage error, exit 2, naming the value and what it takes."""

    def parse(text: str):
        try:
            v = kind(text)
        except (TypeError, ValueError):
            want = "a whole number" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {want}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text}: expected a finite number")
        if (
            (lo is not None and v < lo)
            or (above is not None and v <= above)
            or (hi is not None and v > hi)
        ):
            low = f"more than {above:g}" if above is not None else f"at least {lo:g}"
            span = (
                low
                if hi is None
                else (f"{low} and at most {hi:g}" if above is not None else f"{lo:g} to {hi:g}")
            )
            raise argparse.ArgumentTypeError(f"{text}: expected {span}")
        return v

    parse.__name__ = kind.__name__  # (argparse names the type in its messages)
    return parse


def check_duration(seconds: float | None, flag: str = "--duration") -> None:
    """A --duration must be a positive, finite number of seconds (nan never ends a show, 0
    or a negative one would run a tick): refuse anything else as a usage error."""
    if seconds is not None and not (0.0 < seconds < math.inf):
        raise UsageError(f"{flag} {seconds:g}: expected a positive, finite number of seconds")


def parse_step_latency(text: str | None) -> float | None:
    """--step-latency: None for auto, else milliseconds (0 .. 1000)."""
    if text is None or text == "auto":
        return None
    try:
        ms = float(text)
    except ValueError:
        raise UsageError(f"--step-latency {text}: expected auto or milliseconds") from None
    if not 0.0 <= ms <= 1000.0:
        raise UsageError(f"--step-latency {text}: expected 0-1000 ms")
    return ms
