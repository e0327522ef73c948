"""Progress lines of the long commands (render, bench, pairs): one line on stderr per stage,
with the seconds since the command started, so a minutes-long run says what it is doing.
Results go to stdout (JSON stays clean); `quiet()` turns the lines off."""

from __future__ import annotations

import sys
import time

_t0 = time.monotonic()
_on = True


def say(what: str) -> None:
    if _on:
        print(f"livedance: [{time.monotonic() - _t0:6.1f} s] {what}", file=sys.stderr, flush=True)


def quiet(off: bool = True) -> None:
    global _on
    _on = not off
