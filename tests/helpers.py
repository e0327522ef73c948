"""Helpers every test module may use: the CLI's command line, run it, wait for something
observable."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable


def livedance_cmd(*args: object) -> list[str]:
    """The command line of `livedance ARGS...` run by this interpreter (for Popen, a show
    that runs beside the test)."""
    return [sys.executable, "-m", "livedance", *map(str, args)]


def run_cli(
    *args: object, check: bool = True, env: dict | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """`livedance ARGS...` in a subprocess (this interpreter), output captured; with
    `check`, a non-zero exit fails the test with the command's stderr."""
    proc = subprocess.run(
        livedance_cmd(*args),
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env or dict(os.environ),
    )
    if check and proc.returncode != 0:
        raise AssertionError(
            f"livedance {' '.join(map(str, args))}: exit {proc.returncode}\n{proc.stderr}"
        )
    return proc


def udp_port_taken(port: int, host: str = "127.0.0.1") -> bool:
    """Whether something (an OSC receiver started beside the test) has bound `port`."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, port))
    except OSError:
        return True
    finally:
        s.close()
    return False


def wait_until(pred: Callable[[], object], timeout: float = 5.0, step: float = 0.02) -> bool:
    """Poll `pred` until it is true (returns True) or `timeout` seconds pass (False)."""
    t0 = time.monotonic()
    while True:
        if pred():
            return True
        if time.monotonic() - t0 > timeout:
            return False
        time.sleep(step)


def tagged_processes(tag: str) -> list[int]:
    """The live processes whose environment holds LIVEDANCE_TEST_TAG=`tag` (a command and
    every child it started inherit it): what a test finds still running after a command."""
    want = f"LIVEDANCE_TEST_TAG={tag}".encode()
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as f:
                env = f.read().split(b"\0")
            with open(f"/proc/{d}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if want in env and state != "Z":
            out.append(int(d))
    return out


def zombie_children(pid: int | None = None) -> list[int]:
    """The children of `pid` (this process) that ended and were never reaped."""
    pid = os.getpid() if pid is None else pid
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] == "Z" and int(fields[1]) == pid:
            out.append(int(d))
    return out
