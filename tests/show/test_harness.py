"""The one show harness: every resource a show opens is closed on a refusal and at the end,
in one ExitStack, for a live show and a replay alike."""

import os
import signal
import socket
import threading

import pytest

from livedance.config import Config, apply_overrides
from livedance.errors import LivedanceError
from livedance.show.harness import perform, run_show


def _ours() -> list[str]:
    return [
        t.name for t in threading.enumerate() if t.name.startswith("livedance-") and t.is_alive()
    ]


def test_a_refused_show_closes_what_it_opened(tiny_model, tmp_path):
    """The control port is taken: the show is refused after its recorder and OSC output
    opened, and both are closed again (no take running, no thread left)."""
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    cfg = apply_overrides(
        Config(), [f"osc.control_port={port}", f"record.dir={tmp_path / 'takes'}"]
    )
    before = signal.getsignal(signal.SIGINT)
    try:
        with pytest.raises(LivedanceError, match="already in use"):
            run_show(cfg, "demo", str(tiny_model), ["127.0.0.1:9"], 1.0, quiet=True, window=False)
    finally:
        busy.close()
    assert not _ours()
    assert signal.getsignal(signal.SIGINT) is before
    assert not list((tmp_path / "takes").glob("take-*/poses*"))  # nothing was recorded


def test_a_show_ends_with_every_resource_closed(tiny_model, tmp_path):
    cfg = apply_overrides(Config(), ["osc.control_port=0", f"record.dir={tmp_path}"])
    before = signal.getsignal(signal.SIGTERM)
    r = run_show(cfg, "demo", str(tiny_model), ["127.0.0.1:9"], 1.5, quiet=True, window=False)
    assert r["ticks"] > 30 and len(r["takes"]) == 1 and r["record_error"] is None
    assert not _ours()
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigterm_stops_the_work_and_the_handlers_come_back():
    from contextlib import ExitStack

    stop, stopped = threading.Event(), []
    before = signal.getsignal(signal.SIGTERM)

    def work() -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.wait(5)

    with ExitStack() as stack:
        perform(stack, None, None, stop, work, on_stop=lambda: stopped.append(1))
        assert signal.getsignal(signal.SIGTERM) is not before  # ours, inside the show
    assert stopped == [1] and stop.is_set()
    assert signal.getsignal(signal.SIGTERM) is before


class _Reads:
    """A config section that notes which keys are read."""

    def __init__(self, name, section, log):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_section", section)
        object.__setattr__(self, "_log", log)

    def __getattr__(self, key):
        self._log.add(f"{self._name}.{key}")
        return getattr(self._section, key)


# Keys a headless show on given input, model and targets does not read, and why: the CLI
# turns [audio] source/device/file, [model] path and [osc] targets into those arguments;
# the rest belong to a part this show does not open.
NOT_IN_THIS_SHOW = {
    "audio.source",
    "audio.device",
    "audio.file",
    "model.path",
    "osc.targets",
    "osc.control_host",
    "osc.control_allow",  # the control port is off here
    "midi.api",
    "midi.clock",
    "midi.mapping",  # no [midi] input
    "record.audio",
    "record.autostart",  # no [record] dir
    "tempo.link_publish",
    "tempo.link_quantum",  # [tempo] source is the tracker
    "render.window",
    "render.fullscreen",
    "render.width",
    "render.height",
    "render.msaa",
    "render.shader_dir",
    "render.max_fps",
    "render.scale",
    "render.min_scale",  # headless
    "crew.role",
    "crew.formation",
    "crew.spacing_m",
    "crew.move_bars",
    "crew.canon_beats",
    "crew.spread",
    "crew.stage_radius_m",
    "crew.dancer",  # a solo show ([crew] dancers = 1)
}


def test_every_setting_is_read_by_the_show_it_configures(tiny_model):
    """A setting nothing reads is a setting that silently does nothing (as [features]
    tempo_* once did for `run`): the show reads every key but those of parts it did not
    open."""
    import dataclasses

    log: set[str] = set()
    cfg = Config()
    cfg.osc.control_port = 0
    proxy = type("Cfg", (), {})()
    for f in dataclasses.fields(Config):
        setattr(proxy, f.name, _Reads(f.name, getattr(cfg, f.name), log))
    run_show(proxy, "demo", str(tiny_model), ["127.0.0.1:9"], 0.5, quiet=True, window=False)
    every = {
        f"{s.name}.{k.name}"
        for s in dataclasses.fields(Config)
        for k in dataclasses.fields(getattr(cfg, s.name))
    }
    assert every - log == NOT_IN_THIS_SHOW
    # A crew's show reads every crew key.
    log.clear()
    cfg.crew.dancers = 2
    for f in dataclasses.fields(Config):
        setattr(proxy, f.name, _Reads(f.name, getattr(cfg, f.name), log))
    run_show(proxy, "demo", str(tiny_model), ["127.0.0.1:9"], 0.5, quiet=True, window=False)
    crew = {k for k in every if k.startswith("crew.")}
    assert crew - log == set()
