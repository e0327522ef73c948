import subprocess

import pytest
from helpers import wait_until

from livedance.control.osc_in import ControlServer
from livedance.engine.controls import Controls
from livedance.errors import LivedanceError


def oscsend(port, *args):
    subprocess.run(["oscsend", "localhost", str(port), *map(str, args)], check=True, timeout=10)


@pytest.mark.requires("liblo")
def test_controls_from_liblo_oscsend():
    c = Controls()
    srv = ControlServer(c, 0, seeds=["cmu05_02", "cmu05_05"]).start()
    try:
        p = srv.port
        oscsend(p, "/livedance/ctl/freeze", "i", 1)
        oscsend(p, "/livedance/ctl/energy", "f", 1.5)
        oscsend(p, "/livedance/ctl/stride", "i", 8)
        oscsend(p, "/livedance/ctl/latency_offset_ms", "f", -25)
        oscsend(p, "/livedance/ctl/seed", "s", "cmu05_05")
        oscsend(p, "/livedance/ctl/groove", "f", 0.25)
        oscsend(p, "/livedance/ctl/vigour", "f", 1.5)
        assert wait_until(lambda: srv.applied == 7)
        assert c.freeze and c.energy == 1.5 and c.stride == 8 and c.groove == 0.25
        assert c.vigour == 1.5
        assert c.latency_offset_ms == -25.0 and c.seed_name == "cmu05_05" and c.reseed
        # Malformed, out of range and unknown messages are ignored (and counted).
        oscsend(p, "/livedance/ctl/stride", "i", 99)
        oscsend(p, "/livedance/ctl/energy", "s", "loud")
        oscsend(p, "/livedance/ctl/seed", "s", "nope")
        oscsend(p, "/livedance/ctl/explode", "i", 1)
        oscsend(p, "/elsewhere", "i", 1)
        oscsend(p, "/livedance/ctl/groove", "f", 2.0)
        oscsend(p, "/livedance/ctl/vigour", "f", 9.0)
        assert wait_until(lambda: srv.ignored == 7)
        assert c.stride == 8 and c.energy == 1.5 and c.seed_name == "cmu05_05"
        assert c.groove == 0.25 and c.vigour == 1.5
    finally:
        srv.stop()


def test_binds_localhost_by_default_and_port_in_use():
    c = Controls()
    srv = ControlServer(c, 0).start()
    try:
        assert srv.sock.getsockname()[0] == "127.0.0.1"
        with pytest.raises(LivedanceError, match="already in use"):
            ControlServer(c, srv.port)
    finally:
        srv.stop()


@pytest.mark.requires("liblo")
def test_allow_list_rejects_other_senders():
    c = Controls()
    srv = ControlServer(c, 0, allow=["10.1.2.3"]).start()
    try:
        oscsend(srv.port, "/livedance/ctl/freeze", "i", 1)
        assert wait_until(lambda: srv.ignored == 1)
        assert not c.freeze
    finally:
        srv.stop()


@pytest.mark.requires("liblo")
def test_stage_controls_from_oscsend_are_validated():
    from livedance.control.params import ShowControl
    from livedance.render.stage import StageSettings

    c, st = Controls(), StageSettings()
    show = ShowControl(c, st, seeds=["cmu05_02", "cmu05_05"])
    srv = ControlServer(c, 0, show=show).start()
    try:
        p = srv.port
        oscsend(p, "/livedance/ctl/camera", "s", "top")
        oscsend(p, "/livedance/ctl/dimmer", "f", 0.25)
        oscsend(p, "/livedance/ctl/blackout", "i", 1)
        oscsend(p, "/livedance/ctl/keystone", "ffffffff", 0.1, 0, 1, 0, 1, 1, 0, 0.9)
        oscsend(p, "/livedance/ctl/next_seed")
        oscsend(p, "/livedance/ctl/trail_length", "i", 90)
        assert wait_until(lambda: srv.applied == 6)
        assert st.camera == "top" and st.dimmer == 0.25 and st.blackout
        assert st.keystone == pytest.approx([0.1, 0, 1, 0, 1, 1, 0, 0.9])
        assert c.seed_name == "cmu05_05" and c.reseed and st.trail_length == 90
        oscsend(p, "/livedance/ctl/camera", "s", "side")
        oscsend(p, "/livedance/ctl/dimmer", "f", 3.0)
        oscsend(p, "/livedance/ctl/keystone", "ffffffff", 0, 0, 1, 0, 0, 1, 1, 1)  # bow-tie
        oscsend(p, "/livedance/ctl/keystone", "fff", 0, 0, 1)
        assert wait_until(lambda: srv.ignored == 4)
        assert st.camera == "top" and st.dimmer == 0.25
        assert st.keystone == pytest.approx([0.1, 0, 1, 0, 1, 1, 0, 0.9])
    finally:
        srv.stop()


@pytest.mark.requires("liblo")
def test_style_control_from_oscsend_is_validated():
    from livedance.control.params import ShowControl

    c = Controls()
    show = ShowControl(c, None, styles=["modern", "salsa"])
    srv = ControlServer(c, 0, show=show).start()
    try:
        p = srv.port
        oscsend(p, "/livedance/ctl/style", "s", "salsa")
        assert wait_until(lambda: srv.applied == 1)
        assert c.style == "salsa"
        oscsend(p, "/livedance/ctl/style", "s", "tango")  # unknown: logged, ignored
        oscsend(p, "/livedance/ctl/style", "i", 1)
        assert wait_until(lambda: srv.ignored == 2)
        assert c.style == "salsa"
        oscsend(p, "/livedance/ctl/next_style")
        assert wait_until(lambda: srv.applied == 2)
        assert c.style == "modern"
    finally:
        srv.stop()


@pytest.mark.requires("liblo")
def test_crew_controls_from_oscsend_reach_each_dancer(tiny_model):
    from livedance.audio.demo import DemoSource
    from livedance.config import Config, apply_overrides
    from livedance.control.params import ShowControl
    from livedance.engine.build import build_engine
    from livedance.model.defaults import load_seed, seed_names
    from livedance.model.runtime import FactRuntime

    seeds = {n: load_seed(n) for n in seed_names()}
    cfg = apply_overrides(Config(), ["crew.dancers=3"])
    src = DemoSource("house", seed=2, realtime=False, seconds=1)
    eng = build_engine(cfg, src, FactRuntime(tiny_model), seeds[seed_names()[0]], seeds=seeds)
    show = ShowControl(eng.controls, None, seeds=list(seeds), styles=["modern", "salsa"])
    show.crew = eng.crew
    srv = ControlServer(eng.controls, 0, show=show).start()
    try:
        p = srv.port
        oscsend(p, "/livedance/ctl/dancer/2/style", "s", "salsa")
        oscsend(p, "/livedance/ctl/dancer/3/energy", "f", 0.5)
        oscsend(p, "/livedance/ctl/dancer/3/reseed")
        oscsend(p, "/livedance/ctl/formation", "s", "circle")
        oscsend(p, "/livedance/ctl/role", "s", "canon")
        assert wait_until(lambda: srv.applied == 5)
        crew = eng.crew
        assert crew.dancer(2).style == "salsa" and crew.dancer(3).energy == 0.5
        assert crew.dancer(3).reseed and crew.role == "canon"
        assert crew._formation_wanted == "circle"
        assert eng.controls.style == "" and eng.controls.energy == 1.0  # the show's: untouched
        # Refused, counted, and the show goes on: a dancer out of range, an unknown style,
        # formation or role, a path that is not a dancer's setting.
        oscsend(p, "/livedance/ctl/dancer/4/style", "s", "salsa")
        oscsend(p, "/livedance/ctl/dancer/2/style", "s", "tango")
        oscsend(p, "/livedance/ctl/formation", "s", "square")
        oscsend(p, "/livedance/ctl/role", "s", "solo")
        oscsend(p, "/livedance/ctl/dancer/2", "f", 1.0)
        oscsend(p, "/livedance/ctl/foo/style", "s", "salsa")
        assert wait_until(lambda: srv.ignored == 6)
        assert crew.dancer(2).style == "salsa" and crew.role == "canon"
        assert eng.controls.style == ""
    finally:
        srv.stop()
