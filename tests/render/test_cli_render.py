"""The renderer through the `livedance` script: snapshot, render --video (PNG sequence and
MP4 with the music), bench render, and the real projection window under Xvfb (a
screenshot of the X screen shows the dancer), its fallback without a display, and a
monitor that does not exist."""

import json
import os
import re
import subprocess
import time

import numpy as np
import pytest
import soundfile as sf
from helpers import livedance_cmd
from helpers import run_cli as run
from PIL import Image
from x_screen import dancer_on_screen, window_open

from livedance.audio.demo import DemoTrack


@pytest.fixture(scope="module")
def motion_npz(tmp_path_factory, cmu_bvh_files):
    out = tmp_path_factory.mktemp("render") / "m.npz"
    run("convert", cmu_bvh_files[1], "--out", out)
    return out


@pytest.mark.requires("egl")
def test_snapshot_writes_a_png_with_the_dancer(motion_npz, tmp_path):
    for cam in ("front", "top"):
        out = tmp_path / f"{cam}.png"
        run(
            "snapshot",
            motion_npz,
            "--frame",
            "120",
            "--out",
            out,
            "--camera",
            cam,
            "--size",
            "320x180",
        )
        img = np.asarray(Image.open(out).convert("RGB"))
        assert img.shape == (180, 320, 3)
        assert 0.002 < (img.max(axis=2) > 60).mean() < 0.25  # a figure on black
    bad = run("snapshot", motion_npz, "--frame", "99999", "--out", tmp_path / "x.png", check=False)
    assert bad.returncode == 3 and "out of range" in bad.stderr
    bad = run("snapshot", motion_npz, "--out", tmp_path / "x.png", "--size", "big", check=False)
    assert bad.returncode == 3 and "WIDTHxHEIGHT" in bad.stderr


@pytest.mark.requires("egl", "ffmpeg")
def test_render_video_png_sequence_and_mp4_with_music(tiny_model, tmp_path):
    music = tmp_path / "m.wav"
    sf.write(music, DemoTrack("house", seed=1, bpm=124).render(5.0)[0], 48000)
    # auto timing: the show timed in real time here first, then played with its delays
    proc = run(
        "render",
        music,
        "--model",
        tiny_model,
        "--video",
        tmp_path / "frames",
        "--size",
        "160x90",
        "--duration",
        "4.5",
    )
    assert "timing the show here" in proc.stderr
    frames = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert len(frames) == 270  # 4.5 s at 60 fps
    mp4 = tmp_path / "dance.mp4"
    run(
        "render",
        music,
        "--model",
        tiny_model,
        "--video",
        mp4,
        "--step-latency",
        "30",
        "--size",
        "160x90",
        "--duration",
        "4.5",
    )
    probe = subprocess.run(
        [
            "ffprobe",
            "-v",
            "error",
            "-show_entries",
            "stream=codec_type,nb_frames",
            "-of",
            "json",
            mp4,
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    streams = {s["codec_type"]: s for s in json.loads(probe.stdout)["streams"]}
    assert set(streams) == {"video", "audio"}
    assert abs(int(streams["video"]["nb_frames"]) - 270) <= 1


@pytest.mark.requires("egl")
def test_bench_render_json(bench_render_quick):
    res = bench_render_quick  # `bench render --json --quick`, run once (conftest)
    assert "llvmpipe" in res["renderer"] or res["renderer"]
    assert set(res["offscreen_fps"]) == {"1280x720", "1920x1080"}
    assert all(v > 0 for v in res["offscreen_fps"].values())
    for key, fps in res["offscreen_fps"].items():
        s60, auto = res["scale_for_60fps"][key], res["auto_scale"][key]
        assert 0.25 <= s60["scale"] <= 1.0 and 0.5 <= auto["scale"] <= 1.0
        # A smaller picture is drawn faster: the scale search found more FPS, or needed none.
        assert s60["fps"] >= fps * 0.9 or s60["scale"] == 1.0
        assert s60["reaches_60"] == (s60["fps"] >= 60)


def test_real_window_under_xvfb_shows_the_dancer(tiny_model, x_display, tmp_path):
    env = dict(os.environ, DISPLAY=x_display, XDG_CONFIG_HOME=str(tmp_path))
    proc = subprocess.Popen(
        livedance_cmd(
            "demo",
            "--model",
            str(tiny_model),
            "--duration",
            "8",
            "-q",
            "--set",
            "osc.control_port=0",
            "--osc",
            "127.0.0.1:9479",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        shot = dancer_on_screen(x_display, proc)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert shot is not None, "no dancer on the X screen"
    Image.fromarray(shot).save(tmp_path / "screen.png")
    bright = np.argwhere(shot.max(axis=2) > 60)
    # The window (1280x720 at +40+40) holds the figure: tall and narrow, not a fill.
    assert (bright[:, 0] > 40).all() and (bright[:, 0] < 40 + 720).all()
    assert 0.002 < len(bright) / shot[..., 0].size < 0.1
    frames = int(out.split("window frames")[0].rsplit(",", 1)[1])
    # The window kept drawing: bounded by its own counters (the engine's ticks and the
    # window's frame cap and frame time), not a fixed count a busy machine can miss.
    ticks = int(out.split(" ticks")[0].rsplit(" ", 1)[1])
    m = re.search(r"cap ([\d.]+) FPS, ([\d.]+) ms a frame", out)
    assert m, out
    rate = min(float(m.group(1)), 1000.0 / float(m.group(2)))
    assert frames > 8 and frames >= 0.3 * ticks / 60.0 * rate, out


def test_window_falls_back_to_headless_and_bad_monitor(tiny_model, x_display):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = run(
        "demo",
        "--model",
        tiny_model,
        "--duration",
        "1",
        "-q",
        "--set",
        "osc.control_port=0",
        env=env,
    )
    assert "no display" in proc.stderr and "running headless" in proc.stderr
    proc = run(
        "demo",
        "--model",
        tiny_model,
        "--duration",
        "1",
        "-q",
        "--set",
        "osc.control_port=0",
        "--monitor",
        "7",
        check=False,
        env=dict(os.environ, DISPLAY=x_display),
    )
    assert proc.returncode == 3
    assert "monitor 7: no such monitor; monitors: 0:" in proc.stderr


def test_sigterm_with_the_window_open_stops_cleanly(tiny_model, x_display, tmp_path):
    """SIGTERM once the window is on the X screen (xwininfo sees it; a loaded machine may
    not have drawn a lit figure yet): the show stops within seconds, rc 0, and its
    summary counts the window's frames. Every failure shows the show's stderr."""
    import signal

    env = dict(os.environ, DISPLAY=x_display, XDG_CONFIG_HOME=str(tmp_path))
    proc = subprocess.Popen(
        livedance_cmd(
            "demo",
            "--model",
            str(tiny_model),
            "--duration",
            "120",
            "-q",
            "--set",
            "osc.control_port=0",
            "--osc",
            "127.0.0.1:9480",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        opened = window_open(x_display, proc)
        if opened:
            time.sleep(1.0)  # (a few frames drawn)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert opened, f"the window never opened; stderr:\n{err}"
    assert proc.returncode == 0, err
    assert took < 10, (took, err)
    assert "window frames" in out, (out, err)


@pytest.mark.requires("xdotool")
def test_keys_edit_and_save_the_keystone_and_escape_closes(tiny_model, x_display, tmp_path):
    """Real key presses (xdotool through the X server) into the real window; they go
    through the show's control (validated, and in the recording's control log)."""
    env = dict(os.environ, DISPLAY=x_display, XDG_CONFIG_HOME=str(tmp_path))
    proc = subprocess.Popen(
        livedance_cmd(
            "demo",
            "--model",
            str(tiny_model),
            "--duration",
            "60",
            "-q",
            "--set",
            "osc.control_port=0",
            "--osc",
            "127.0.0.1:9482",
            "--record",
            str(tmp_path / "rec"),
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        deadline = time.monotonic() + 60
        wid = ""
        while time.monotonic() < deadline and not wid:
            r = subprocess.run(
                ["xdotool", "search", "--name", "livedance"],
                env=env,
                capture_output=True,
                text=True,
            )
            wid = r.stdout.split()[0] if r.stdout.split() else ""
            time.sleep(0.3)
        assert wid, "the window did not appear"
        time.sleep(1.0)

        def key(*names):
            # No window manager on Xvfb: focus the window, then type (XTEST events).
            subprocess.run(
                ["xdotool", "windowfocus", "--sync", wid, "key", "--delay", "80", *names],
                env=env,
                check=True,
                capture_output=True,
            )

        key("h", "2", "k", "Right", "Right", "Right", "Up", "s")
        saved = tmp_path / "livedance" / "stage.toml"
        deadline = time.monotonic() + 10
        while not saved.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert saved.exists(), "S did not save the calibration"
        key("a")  # the next avatar
        time.sleep(1.0)
        key("Escape")
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    from livedance.render.state import load_state

    ks = load_state(tmp_path / "livedance" / "stage.toml")["keystone"]
    assert ks[0] == pytest.approx(0.03, abs=1e-6) and ks[1] == pytest.approx(0.01, abs=1e-6)
    assert ks[2:] == pytest.approx([1.0, 0.0, 1.0, 1.0, 0.0, 1.0])
    from livedance.record.session import open_session

    logged = [
        (c["kind"], c["name"], c["value"])
        for c in open_session(tmp_path / "rec" / "take-001").controls
    ]
    assert ("param", "hud", True) in logged and ("param", "camera", "three_quarter") in logged
    assert ("action", "next_avatar", None) in logged  # A: on to the next avatar
    # Three rights and an up: the recorder keeps a parameter's last value of each batch it
    # writes, so a busy machine logs fewer steps, the last of them the saved corners.
    steps = [v for _, name, v in logged if name == "keystone"]
    assert 1 <= len(steps) <= 4 and steps[-1] == pytest.approx(ks)
