"""Screenshots of a real X screen (Xvfb) through PIL's xcb reader, independent of our GL."""

import time

import numpy as np
from PIL import ImageGrab


def dancer_on_screen(
    display: str,
    proc=None,
    timeout: float = 60.0,
    every: float = 0.5,
) -> np.ndarray | None:
    """The first screenshot in which a figure is lit (> 0.2 % of pixels bright), or None
    if none came within `timeout` (or `proc` ended first)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (proc is None or proc.poll() is None):
        img = np.asarray(ImageGrab.grab(xdisplay=display).convert("RGB"))
        if (img.max(axis=2) > 60).mean() > 0.002:
            return img
        time.sleep(every)
    return None


def window_open(display: str, proc=None, title: str = "livedance", timeout: float = 90.0) -> bool:
    """Whether a window named `title` is mapped on the X screen within `timeout` (or
    `proc` ended first), read by x11-utils' xwininfo: the window is there whether or not
    a loaded machine has drawn a lit figure in it yet."""
    import os
    import subprocess

    env = dict(os.environ, DISPLAY=display)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (proc is None or proc.poll() is None):
        r = subprocess.run(
            ["xwininfo", "-root", "-tree"], capture_output=True, text=True, env=env, timeout=10
        )
        if f'"{title}"' in r.stdout:
            return True
        time.sleep(0.25)
    return False
