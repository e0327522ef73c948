"""The model process ends with the command that started it, quietly, whatever ends it:
a terminal's Ctrl-C (SIGINT to the whole process group), SIGTERM, the show's end while a
replacement process is still starting, and the short timed take `render` and `bench
dancer` run first. Nothing is left running and no child is left unreaped (a zombie)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import uuid

import numpy as np
import pytest
from helpers import livedance_cmd, tagged_processes, zombie_children

from livedance.config import Config
from livedance.model.defaults import default_model_path, load_seed
from livedance.model.process import ModelUnavailable, ProcessRuntime
from livedance.show.timing import show_timing


@pytest.fixture
def tag(monkeypatch) -> str:
    """A tag every process started from here on carries in its environment."""
    t = uuid.uuid4().hex
    monkeypatch.setenv("LIVEDANCE_TEST_TAG", t)
    return t


def _gone(tag: str, timeout: float = 5.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while (left := tagged_processes(tag)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def _model_child(tag: str, parent: int, timeout: float = 60.0) -> int | None:
    """The model process `parent` started (its own session: found by the tag)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for pid in tagged_processes(tag):
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    if b"livedance.model.process" in f.read():
                        return pid
            except OSError:
                continue
        time.sleep(0.2)
    return None


def test_closing_while_a_new_model_process_starts_leaves_nothing(tag, capfd):
    """The model process killed just before the show ends (the replacement is still
    starting when close comes): the replacement is ended and reaped, and nothing prints a
    traceback (it printed BrokenPipeError before)."""
    for wait in (0.0, 0.4, 1.5):
        rt = ProcessRuntime(default_model_path())
        cfg = rt.config
        motion = load_seed()[-cfg.motion_frames :]
        audio = np.zeros((cfg.audio_frames, cfg.audio_dim), np.float32)
        rt.predict(motion, audio)
        os.kill(rt.pid, signal.SIGKILL)
        time.sleep(0.1)
        with pytest.raises(ModelUnavailable):
            rt.predict(motion, audio)  # (starts the replacement)
        time.sleep(wait)
        rt.close()
        assert not rt.alive
        assert _gone(tag) == [], f"close {wait} s into the restart left a model process"
        assert zombie_children() == []
    err = capfd.readouterr().err
    assert "Traceback" not in err, err


def test_the_timed_take_leaves_no_model_process_or_zombie(tag):
    """`render` and `bench dancer` time the show first (show/timing.py): its model
    process is ended and reaped with it (it stayed <defunct> for the rest of a bench)."""
    cfg = Config()
    cfg.model.process = True
    timing = show_timing(None, cfg, seconds=2.0)
    assert timing.strides  # (the take ran)
    assert _gone(tag, 2.0) == [] and zombie_children() == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_to_the_whole_group_stops_the_show_quietly(tag, sig):
    """As a terminal sends Ctrl-C: to every process of the foreground group. The show
    stops cleanly, says so, prints no traceback, and its model process goes with it."""
    proc = subprocess.Popen(
        livedance_cmd("demo", "-q", "--set", "osc.control_port=0", "--no-window"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # (the test's own group is left out of the signal)
    )
    try:
        child = _model_child(tag, proc.pid)
        assert child is not None, "no model process started"
        time.sleep(1.5)  # (the show running)
        os.killpg(proc.pid, sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert "stopped after" in out, (out, err)
    assert proc.returncode == 0, err
    assert _gone(tag) == [], "the model process outlived the show"
