"""Shared fixtures: the committed real data (tests/data/shared), services, a tiny model and
a clean HOME for every test run; the system packages tests need (`requires`)."""

from __future__ import annotations

import functools
import importlib.machinery
import json
import os
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from livedance.audio.device import jack_server_running

REPO = Path(__file__).resolve().parents[1]


class _WithoutTriton(importlib.machinery.PathFinder):
    """The path finder, blind to triton. One LLVM per process: Mesa's llvmpipe (the EGL
    tests draw in this process) and triton each carry one, and importing triton once an
    EGL context has existed segfaults. torch imports triton only to probe for it
    (torch._dynamo, which every torch.optim optimizer loads, and CUDA's start-up); the
    tests' torch needs none, as CI's CPU build has none. Hidden, not blocked: find_spec
    and import both say 'not installed', so torch takes its no-triton paths."""

    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        if fullname.partition(".")[0] == "triton":
            return None
        return super().find_spec(fullname, path, target)


if "triton" not in sys.modules:
    sys.meta_path[:] = [
        _WithoutTriton if f is importlib.machinery.PathFinder else f for f in sys.meta_path
    ]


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
    require("jackd")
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
    require("jackd")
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


@pytest.fixture(scope="session")
def bench_model_quick():
    """`livedance bench model --preset tiny --quick --json`, run once for the tests that
    read it (its stages on stderr, its JSON on stdout): the same command twice was twice
    the cost for nothing."""
    from helpers import run_cli

    return run_cli("bench", "model", "--preset", "tiny", "--quick", "--json")


@pytest.fixture(scope="session")
def bench_render_quick() -> dict:
    """`livedance bench render --json --quick`'s report, run once for the tests that read
    it (offscreen frames at two sizes, with capsules and each avatar, on llvmpipe: the
    longest command in the suite on 2 cores)."""
    from helpers import run_cli

    require("egl")
    return json.loads(run_cli("bench", "render", "--json", "--quick").stdout)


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
    require("xvfb")
    display = os.environ.get("LIVEDANCE_XDISPLAY")
    if display and _x_up(display):
        yield display
        return
    # A free display number, Xvfb's pick (-displayfd: it writes the number once it
    # answers), so that runs side by side on one machine never share one server.
    r, w = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(w), "-screen", "0", "1920x1080x24", "-nolisten", "tcp"],
        pass_fds=(w,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(w)
    with os.fdopen(r) as pipe:
        ready = select.select([pipe], [], [], 15)[0]
        number = pipe.readline().strip() if ready else ""
    assert number, f"Xvfb did not come up (exit {proc.poll()})"
    display = f":{number}"
    assert _x_up(display), f"Xvfb {display} does not answer"
    yield display
    proc.terminate()
    proc.wait(10)


# The fixtures that start a service, and the system package each needs.
LIVE_FIXTURES = {"jack_server": "jackd", "start_jackd": "jackd", "x_display": "xvfb"}


def _tools(*names: str):
    return lambda: all(shutil.which(n) for n in names)


_x = _tools("Xvfb", "xdpyinfo")


def _jack() -> bool:
    """jackd and its tools, and PortAudio (the devices are opened through its JACK API)."""
    import ctypes.util

    return _tools("jackd", "jack_wait", "jack_lsp")() and bool(
        ctypes.util.find_library("portaudio")
    )


@functools.cache
def _egl() -> bool:
    """Whether offscreen OpenGL works here: asked in a child process, so that this one
    loads no GL driver for the asking."""
    code = "import moderngl; moderngl.create_context(standalone=True, backend='egl').release()"
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return proc.returncode == 0


# What the tests need beyond pip: the Debian/Ubuntu packages that provide it and how its
# presence is told. A test asks with `@pytest.mark.requires(NAME)` or through a fixture
# above (jack_server, start_jackd: "jackd"; x_display: "xvfb"); every such test is marked
# `live`, so `pytest -m "not live"` needs none of them. Where one is missing the test is
# skipped, the summary naming what to install; in CI (the variable CI set, as .ci/run
# sets it) it fails instead: CI runs every test.
SYSTEM = {
    "jackd": ("JACK (jackd, jack_wait) or PortAudio", "jackd2 libportaudio2", _jack),
    "xvfb": (
        "an X server (Xvfb, xdpyinfo)",
        "xvfb x11-utils libgl1 libglx-mesa0 libgl1-mesa-dri",
        _x,
    ),
    "xdotool": ("xdotool", "xdotool", _tools("xdotool")),
    "ffmpeg": ("ffmpeg", "ffmpeg", _tools("ffmpeg", "ffprobe")),
    "liblo": ("liblo's oscdump/oscsend", "liblo-tools", _tools("oscdump", "oscsend")),
    "egl": ("offscreen OpenGL (Mesa's EGL)", "libegl1 libegl-mesa0 libgl1-mesa-dri", _egl),
}
_present: dict[str, bool] = {}
_missing: set[str] = set()


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() not in ("", "0", "false", "no")


def require(name: str) -> None:
    """Skip the test (fail it in CI) where the system package `name` is not installed."""
    what, packages, present = SYSTEM[name]
    if _present.setdefault(name, present()):
        return
    why = f"{what} is not installed: sudo apt install {packages}"
    if in_ci():
        pytest.fail(f"{why} (CI runs every test; bash .ci/run installs them)", pytrace=False)
    _missing.add(name)
    pytest.skip(why)


def pytest_collection_modifyitems(config, items) -> None:
    """`live`: tests that need a real service (a JACK server, an X server, the ones
    .ci/services.sh starts) or another system package (`requires`); `pytest -m "not
    live"` runs the rest alone, quickly, with nothing but pip's packages."""
    for item in items:
        fixtures = set(getattr(item, "fixturenames", ()))
        if fixtures & LIVE_FIXTURES.keys() or item.get_closest_marker("requires"):
            item.add_marker(pytest.mark.live)
            for mark in item.iter_markers("requires"):
                unknown = set(mark.args) - set(SYSTEM)
                assert not unknown, f"{item.nodeid}: requires {unknown}: not in SYSTEM"


def pytest_runtest_setup(item) -> None:
    """What a test needs, asked before its fixtures are built (a skip costs nothing)."""
    fixtures = getattr(item, "fixturenames", ())
    for name in [LIVE_FIXTURES[f] for f in fixtures if f in LIVE_FIXTURES] + [
        n for mark in item.iter_markers("requires") for n in mark.args
    ]:
        require(name)


def pytest_terminal_summary(terminalreporter) -> None:
    if _missing:
        packages = " ".join(dict.fromkeys(" ".join(SYSTEM[n][1] for n in sorted(_missing)).split()))
        terminalreporter.write_line(
            f"skipped for want of system packages (CI runs them): sudo apt install {packages}",
            yellow=True,
        )
