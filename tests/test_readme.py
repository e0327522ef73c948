"""The README as a newcomer follows it: every command in its bash blocks is either run
here as written (the quick ones, from a fresh folder beside a clone's tests/data) or
named below with why it is not (an install, the suite itself, a training run). A command
added to the README without a place here fails the test."""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import tagged_processes

ROOT = Path(__file__).resolve().parents[1]

# Commands not run, by their first words, and why.
NOT_RUN = {
    "pip install": "an install (CI's own install runs it)",
    "apt-get": "a system install (.ci/run does it)",
    "echo 'jackd2": "a system install's answer (.ci/run does it)",
    "DEBIAN_FRONTEND=noninteractive apt-get": "a system install (.ci/run does it)",
    "python -m pytest": "the suite itself",
    "livedance train": "a training run on a dataset a clone does not hold",
    "livedance export runs/aist-live": "needs that training run",
    "livedance run --model aist-live.onnx": "needs that training run",
}


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        for line in block.splitlines():
            cmd = line.split("  #", 1)[0].strip()
            if cmd and not cmd.startswith("#"):
                out.append(cmd)
    return out


def _why_not(cmd: str) -> str | None:
    return next((why for k, why in NOT_RUN.items() if cmd.startswith(k)), None)


def test_every_readme_command_is_run_here_or_says_why_not():
    cmds = readme_commands()
    assert any(c.startswith("livedance demo") for c in cmds)
    run = [c for c in cmds if _why_not(c) is None]
    assert all(c.startswith("livedance ") for c in run), run


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    """A fresh folder with the clone's tests/data where the README expects it; no
    display (the window is the window tests' business); a tag on every process."""
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(ROOT / "tests" / "data")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setenv("LIVEDANCE_TEST_TAG", tag := os.urandom(8).hex())
    return tmp_path, tag


def _argv(cmd: str) -> list[str]:
    words = shlex.split(cmd)
    assert words[0] == "livedance"
    return [sys.executable, "-m", "livedance", *words[1:]]


def test_the_quick_readme_commands_run_as_written(fresh):
    """In order (the second convert reads the first's output); `livedance demo` runs
    until Ctrl-C, as the Quick start says: it is stopped so, and must say it stopped."""
    folder, tag = fresh
    for cmd in readme_commands():
        if _why_not(cmd) is not None:
            continue
        if cmd.split("  #")[0].strip() == "livedance demo":
            proc = subprocess.Popen(
                _argv(cmd), cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True, start_new_session=True,
            )  # fmt: skip
            try:
                time.sleep(8.0)
                assert proc.poll() is None, proc.communicate()[1][-2000:]
                os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C
                out, err = proc.communicate(timeout=60)
            finally:
                if proc.poll() is None:
                    proc.kill()
            assert proc.returncode == 0 and "stopped after" in out, (cmd, out, err[-2000:])
            assert "Traceback" not in err, err
            continue
        r = subprocess.run(_argv(cmd), cwd=folder, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, (cmd, r.stderr[-2000:])
        assert "Traceback" not in r.stderr, r.stderr
    assert (folder / "bvh" / "05_03.bvh").exists() and (folder / "dance.bvh").exists()
    assert tagged_processes(tag) == []
