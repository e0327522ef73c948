"""A show with the skinned mannequin in the real projection window (glfw on Xvfb, Mesa's
llvmpipe): the engine keeps 60 ticks a second while the window draws the avatar, which is
on the X screen; `bench render` reports the mannequins beside the capsules."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from helpers import livedance_cmd
from pythonosc.udp_client import SimpleUDPClient
from x_screen import dancer_on_screen

from livedance.render.avatar import DATA_DIR

DURATION = 12.0


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _crafted_avatars(folder: Path) -> list[Path]:
    """Two files a stranger could hand a VJ: a buffer read from outside the folder, and
    one declaring 100 000 accessors (which, before the bounded reader, never finished
    loading live and dropped ticks every second)."""
    g = pygltflib.GLTF2().load(str(DATA_DIR / "human-male.glb"))
    doc = json.loads(g.gltf_to_json())
    out = []
    for name, change in (
        ("outside.gltf", {"buffers": [{"byteLength": 64, "uri": "../../etc/passwd"}]}),
        ("counts.gltf", {"accessors": [{"count": 1}] * 100_000}),
    ):
        p = folder / name
        p.write_text(json.dumps(dict(doc, **change)))
        out.append(p)
    return out


def test_a_show_with_the_avatar_keeps_60_ticks_a_second_with_the_window_open(
    tiny_model, x_display, tmp_path
):
    """... and while avatars are changed live: two crafted files refused by name (the
    mannequin kept) and a good one switched to, all off the tick."""
    env = dict(os.environ, DISPLAY=x_display, XDG_CONFIG_HOME=str(tmp_path))
    port = _free_udp_port()
    crafted = _crafted_avatars(tmp_path)
    t0 = time.monotonic()
    proc = subprocess.Popen(
        livedance_cmd(
            "demo",
            "--model",
            str(tiny_model),
            "--duration",
            str(DURATION),
            "-q",
            "--set",
            f"osc.control_port={port}",
            "--set",
            'render.avatar="mannequin"',
            "--osc",
            "127.0.0.1:9483",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        shot = dancer_on_screen(x_display, proc)
        ctl = SimpleUDPClient("127.0.0.1", port)
        for value in (*map(str, crafted), "mannequin-female"):
            ctl.send_message("/livedance/ctl/avatar", value)
            time.sleep(1.0)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert time.monotonic() - t0 < DURATION + 60
    assert shot is not None, "no dancer on the X screen"
    bright = np.argwhere(shot.max(axis=2) > 60)
    assert 0.002 < len(bright) / shot[..., 0].size < 0.1
    ticks = int(re.search(r"stopped after (\d+) ticks", out).group(1))
    dropped = int(re.search(r"dropped (\d+)", out).group(1))
    frames = int(out.split("window frames")[0].rsplit(",", 1)[1])
    # The engine's 60 Hz clock is the audio's: the demo plays for DURATION seconds.
    assert abs(ticks - 60 * DURATION) <= 0.03 * 60 * DURATION, out
    # Dropped ticks come from the machine's other load (a shared 2-core VM stalls now
    # and then), not from the window: the avatar's draw releases the interpreter lock.
    assert dropped <= 0.05 * ticks, out
    assert frames > 30, out
    for p, why in zip(crafted, ("leaves the avatar's folder", "100000 accessors"), strict=True):
        assert f"avatar {p} refused, keeping mannequin" in err and why in err, err
    assert "Traceback" not in err and "UserWarning" not in err, err


@pytest.mark.requires("egl")
def test_bench_render_reports_the_avatars_beside_the_capsules(bench_render_quick):
    res = bench_render_quick  # `bench render --json --quick`, run once (conftest)
    for name in ("mannequin", "mannequin-female"):
        for key in ("1280x720", "1920x1080"):
            a = res["avatars"][name][key]
            assert a["triangles"] > 10000 and a["fps"] > 0
            assert 0.5 <= a["auto_scale"] <= 1.0
            assert a["ratio_to_capsules"] > 0 and a["capsules_ms_at_that_scale"] > 0
