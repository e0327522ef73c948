"""Shared fixtures: the committed real data (tests/data/shared), services, a tiny model and
a clean HOME for every test run."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from livedance.audio.device import jack_server_running

REPO = Path(__file__).resolve().parents[1]


def _shared_dir() -> Path:
    """tests/data/shared (committed: a fresh clone tests on its own), or the folder
    LIVEDANCE_SHARED names (a shared/ with a data/ inside)."""
    env = os.environ.get("LIVEDANCE_SHARED")
    return Path(env) if env else REPO / "tests" / "data" / "shared"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real motion and music the tests read. Its absence is an error, not a skip."""
    d = _shared_dir()
    data = d / "data" if (d / "data").is_dir() else d
    assert (data / "motion" / "cmu_subject05").is_dir(), (
        f"shared data not found at {data}; set LIVEDANCE_SHARED to the shared/ folder"
    )
    return data


@pytest.fixture(scope="session")
def cmu_bvh_files(shared_data: Path) -> list[Path]:
    files = sorted((shared_data / "motion" / "cmu_subject05").glob("*.bvh"))
    assert len(files) == 16
    return files


@pytest.fixture(autouse=True, scope="session")
def _isolated_home(tmp_path_factory: pytest.TempPathFactory) -> None:
    # Mesa, onnxruntime and audio servers write caches under $HOME.
    os.environ["HOME"] = str(tmp_path_factory.mktemp("home"))


@pytest.fixture(scope="session")
def jack_server() -> str:
    """A running JACK dummy server (a real, clocked audio device): the one .ci/services.sh
    started, else one started here. This process never loads PortAudio (capture runs in a
    child process), so the server may stop before we exit."""
    assert shutil.which("jackd"), "jackd is not installed (apt install jackd2; see .ci/run)"
    server = os.environ.get("JACK_DEFAULT_SERVER") or os.environ.get("LIVEDANCE_JACK_SERVER")
    if server and jack_server_running(server):
        os.environ["JACK_DEFAULT_SERVER"] = server
        yield server
        return
    server = "livedance_test"
    proc = start_jackd(server)
    os.environ["JACK_DEFAULT_SERVER"] = server
    yield server
    proc.terminate()
    proc.wait(10)


@pytest.fixture(name="start_jackd")
def _start_jackd_fixture():
    """A function that starts a private JACK dummy server by name (the caller stops it)."""
    return start_jackd


def _start_service(cmd: list[str], is_up, what: str) -> subprocess.Popen:
    """Start a server process and wait (15 s at most) until `is_up()` says it answers."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 15
    while not is_up():
        assert proc.poll() is None, f"{what} exited with {proc.returncode}"
        assert time.monotonic() < deadline, f"{what} did not come up"
        time.sleep(0.1)
    return proc


def start_jackd(server: str) -> subprocess.Popen:
    return _start_service(
        ["jackd", "-n", server, "--no-realtime", "-d", "dummy", "-r", "48000", "-p", "256"],
        lambda: jack_server_running(server),
        f"jackd -n {server}",
    )


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory) -> Path:
    """A tiny FACT with random weights, exported to ONNX (the live runtime's input)."""
    import torch

    from livedance.model.config import load_model_config
    from livedance.model.export import export_onnx, identity_norm
    from livedance.model.fact import FACT

    torch.manual_seed(0)
    cfg = load_model_config("tiny")
    return export_onnx(
        FACT(cfg).eval(), identity_norm(cfg), tmp_path_factory.mktemp("tiny") / "tiny.onnx"
    )[0]


def _x_up(display: str) -> bool:
    try:
        return (
            subprocess.run(
                ["xdpyinfo"], env=dict(os.environ, DISPLAY=display), capture_output=True, timeout=5
            ).returncode
            == 0
        )
    except (OSError, subprocess.TimeoutExpired):
        return False


@pytest.fixture(scope="session")
def x_display() -> str:
    """A real X server (Xvfb, 1920x1080): the one .ci/services.sh started, else one started
    here. Tests pass it to child processes as DISPLAY; this process never opens GLX."""
    assert shutil.which("Xvfb"), "Xvfb is not installed (apt install xvfb; see .ci/run)"
    display = os.environ.get("LIVEDANCE_XDISPLAY")
    if display and _x_up(display):
        yield display
        return
    display = ":97"
    proc = _start_service(
        ["Xvfb", display, "-screen", "0", "1920x1080x24", "-nolisten", "tcp"],
        lambda: _x_up(display),
        f"Xvfb {display}",
    )
    yield display
    proc.terminate()
    proc.wait(10)


LIVE_FIXTURES = {"jack_server", "start_jackd", "x_display"}


def pytest_collection_modifyitems(config, items) -> None:
    """`live`: tests that need a real service (a JACK server, an X server), the ones
    .ci/services.sh starts; `pytest -m "not live"` runs the rest alone, quickly."""
    for item in items:
        if LIVE_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.live)
