"""A crew on OSC: every dancer K as /livedance/pK/... in core, td and packed (dancer 1's
layout repeated, each bundle within one datagram), read back by python-osc and by liblo's
oscdump; a VMC target picks its dancer (HOST:PORT:vmc?dancer=K); /livedance/crew from the
engine's OSC output; a solo tick after all this is still today's bytes; the 8-dancer tick
allocates nothing lasting and little at all."""

import logging
import subprocess
import time
import tracemalloc

import numpy as np
import pytest
from crew import SPACING_M, crew_tick
from helpers import udp_port_taken, wait_until
from pythonosc.osc_bundle import OscBundle
from test_vmc import read_vmc
from udp_peer import UdpPeer

from livedance.errors import ConfigError
from livedance.motion.skeleton import SMPL_JOINT_NAMES
from livedance.osc.encode import MAX_DATAGRAM, TD_CHANNELS, PoseEncoder
from livedance.osc.sender import OscOut, parse_target


def bundles(datagrams):
    """[(address, params) of each message] per datagram, by python-osc."""
    return [[(m.address, list(m.params)) for m in OscBundle(bytes(d))] for d in datagrams]


def with_prefix(msgs, k):
    return [(a.replace(f"/livedance/p{k}/", "/livedance/p1/"), p) for a, p in msgs]


@pytest.mark.parametrize("profile, per_dancer", [("core", 3), ("td", 6), ("packed", 1)])
def test_every_dancer_is_dancer_1s_layout_under_its_own_prefix(profile, per_dancer):
    tick = crew_tick(8, 42, seconds=0.7, phase=0.25)
    enc = PoseEncoder(profile)  # prepared for one dancer: grows to the crew once
    grams = [bytes(d) for d in enc.encode(tick)]
    assert len(grams) == 8 * per_dancer
    assert all(len(d) <= MAX_DATAGRAM for d in grams)
    assert all(d.startswith(b"#bundle\0") for d in grams)
    assert {d[8:16] for d in grams} == {b"\0" * 7 + b"\1"}  # one time tag: immediately
    got = bundles(grams)
    # Dancer 1's bundles are what a solo encoder sends for dancer 1's pose alone.
    solo_tick = crew_tick(1, 42, seconds=0.7, phase=0.25)
    solo = [bytes(d) for d in PoseEncoder(profile).encode(solo_tick)]
    assert grams[:per_dancer] == solo
    for k, d in enumerate(tick.dancers, start=1):
        mine = got[(k - 1) * per_dancer : k * per_dancer]
        # Only /livedance/pK/ addresses (and the shared frame message) in dancer K's.
        for msgs in mine:
            for a, _ in msgs:
                assert a == "/livedance/frame" or a.startswith(f"/livedance/p{k}/"), (k, a)
        # The same addresses as dancer 1's, in the same order, the same frame message.
        assert [[a for a, _ in with_prefix(m, k)] for m in mine] == [
            [a for a, _ in m] for m in got[:per_dancer]
        ]
        by = {a: p for m in mine for a, p in m}
        if profile != "td":
            assert by["/livedance/frame"][0] == 42
            assert by["/livedance/frame"][1:] == pytest.approx([0.7, 0.25])
        if profile == "core":
            assert by[f"/livedance/p{k}/root/trans"] == pytest.approx(d.trans, abs=1e-6)
            for j, name in enumerate(SMPL_JOINT_NAMES):
                assert by[f"/livedance/p{k}/{name}/pos"] == pytest.approx(d.positions[j], abs=1e-6)
                assert by[f"/livedance/p{k}/{name}/rot"] == pytest.approx(d.quats[j], abs=1e-6)
        elif profile == "td":
            for j, name in enumerate(SMPL_JOINT_NAMES):
                for c, ch in enumerate(TD_CHANNELS):
                    want = d.positions[j, c] if c < 3 else d.euler[j, c - 3]
                    assert by[f"/livedance/p{k}/{name}:{ch}"] == pytest.approx([want], abs=1e-4)
        else:
            assert by[f"/livedance/p{k}/pos"] == pytest.approx(d.positions.ravel(), abs=1e-6)
            assert by[f"/livedance/p{k}/rot"] == pytest.approx(d.quats.ravel(), abs=1e-6)
    # A solo tick after the crew: today's bytes again (the buffers hold no crew leftovers).
    assert [bytes(d) for d in enc.encode(solo_tick)] == solo


@pytest.mark.requires("liblo")
def test_oscdump_reads_every_dancer_of_a_crew_of_8(tmp_path):
    """liblo (an independent OSC parser) gets every message of every dancer, core and td
    (its output to a file: a tick of 8 is more than a pipe holds unread)."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    dump = (tmp_path / "dump.txt").open("w")
    proc = subprocess.Popen(["oscdump", "-L", str(port)], stdout=dump)
    try:
        assert wait_until(lambda: udp_port_taken(port), 10)
        out = OscOut([parse_target(f"127.0.0.1:{port}"), parse_target(f"127.0.0.1:{port}/td")])
        try:
            tick = crew_tick(8, 7, seconds=0.5, phase=0.25)
            out.send_pose(tick)
            n = 8 * (3 + 49 + 144)  # frame messages, core and td messages of 8 dancers
            wait_until(lambda: len((tmp_path / "dump.txt").read_text().splitlines()) >= n, 5)
        finally:
            out.close()
    finally:
        proc.terminate()
        proc.wait(5)
        dump.close()
    text = (tmp_path / "dump.txt").read_text()
    lines = [ln.split(" ", 1)[1] for ln in text.splitlines() if " " in ln]
    assert sum(ln == "/livedance/frame iff 7 0.500000 0.250000" for ln in lines) == 8 * 3
    for k, d in enumerate(tick.dancers, start=1):
        core = [ln for ln in lines if ln.startswith(f"/livedance/p{k}/") and ":" not in ln]
        td = [ln for ln in lines if ln.startswith(f"/livedance/p{k}/") and ":" in ln]
        assert len(core) == 24 * 2 + 1 and len(td) == 24 * 6, k
        x = float(next(ln for ln in td if ln.startswith(f"/livedance/p{k}/pelvis:tx")).split()[2])
        assert abs(x - d.positions[0, 0]) < 1e-5


def test_vmc_target_dancer_selector_parses_and_refuses_bad_ones():
    t = parse_target("10.0.0.5:39539:vmc?dancer=3")
    assert (t.host, t.port, t.profile, t.dancer) == ("10.0.0.5", 39539, "vmc", 3)
    assert parse_target("10.0.0.5:39539/vmc?dancer=8").dancer == 8
    assert parse_target("[::1]:39539/vmc?dancer=2").host == "::1"
    assert parse_target("h:39539?dancer=2", default_profile="vmc").dancer == 2
    assert parse_target("h:39539:vmc").dancer == 1
    for spec, why in (
        ("h:1:vmc?dancer=0", "dancer 0 is out of range (a crew has dancers 1..8)"),
        ("h:1:vmc?dancer=9", "dancer 9 is out of range"),
        ("h:1:vmc?dancer=two", "dancer 'two' is not a number"),
        ("h:1:vmc?dancer=", "dancer '' is not a number"),
        ("h:1:vmc?dancers=2", "unknown option 'dancers=2'"),
        ("h:1:vmc?", "unknown option ''"),
        ("h:1:vmc?dancer=1&dancer=2", "dancer= given twice"),
        ("h:1:core?dancer=2", "dancer= is for the vmc profile"),
        ("h:1:td?dancer=1", "dancer= is for the vmc profile"),
    ):
        with pytest.raises(ConfigError, match="OSC target '" + spec.replace("?", r"\?")) as e:
            parse_target(spec)
        assert why in str(e.value), (spec, str(e.value))


def test_each_vmc_target_gets_its_dancer_and_a_missing_one_gets_nothing(caplog):
    peers = [UdpPeer() for _ in range(3)]
    out = OscOut(
        [
            parse_target(f"127.0.0.1:{peers[0].port}/vmc"),
            parse_target(f"127.0.0.1:{peers[1].port}/vmc?dancer=3"),
            parse_target(f"127.0.0.1:{peers[2].port}/vmc?dancer=5"),
        ]
    )
    try:
        with pytest.raises(ConfigError, match=r"vmc\?dancer=5'.*dancer 5, but the show has 3"):
            out.check_crew(3)
        out.check_crew(5)  # a crew of 5 has them all
        tick = crew_tick(3, 9, seconds=0.15)
        with caplog.at_level(logging.WARNING, "livedance.osc.sender"):
            out.send_pose(tick)
        assert "dancer 5, but this tick has 3 dancers; nothing is sent there" in caplog.text
    finally:
        out.close()
    got = [p.close(0.3) for p in peers]
    assert len(got[0]) == 2 and len(got[1]) == 2 and got[2] == []
    for grams, d in ((got[0], tick.dancers[0]), (got[1], tick.dancers[2])):
        v = read_vmc(grams)
        # The root: the dancer's pelvis on the floor, x mirrored (Unity's frame).
        assert np.allclose(v["root"][1][:3], [-d.positions[0, 0], 0, d.positions[0, 2]], atol=1e-5)
        assert np.allclose(v["bones"]["Hips"][3:], d.quats[0] * [1, -1, -1, 1], atol=1e-6)
    assert abs(read_vmc(got[1])["root"][1][0] + 2 * SPACING_M) < 0.5  # dancer 3's place


def test_the_engines_osc_output_announces_the_crew(tiny_model):
    """OscOutput on a real engine (the tiny model, offline) whose ticks a crew wraps:
    /livedance/crew 3 before the first crew tick and after each status, /livedance/crew
    1 when the crew goes; a solo tick never sends it."""
    from dataclasses import replace

    from livedance.audio.source import ArraySource
    from livedance.config import Config
    from livedance.engine.build import build_engine
    from livedance.model.defaults import load_seed
    from livedance.model.runtime import FactRuntime
    from livedance.osc.output import OscOutput

    peer = UdpPeer()
    osc = OscOut([parse_target(f"127.0.0.1:{peer.port}")])
    output = OscOutput(osc)
    cfg = Config()
    cfg = replace(cfg, model=replace(cfg.model, stride=4))
    rt = FactRuntime(tiny_model)
    audio = np.random.default_rng(0).normal(0, 0.1, 48000).astype(np.float32)
    eng = build_engine(cfg, ArraySource(audio, 48000), rt, load_seed())
    crews = iter([1, 3, 3, 3, 1])
    ticks = [0]

    def crewed(pose, engine):
        n = next(crews, None)
        if n is not None:  # five ticks: solo, a crew of 3 for three, solo again
            ticks[0] += 1
            if ticks[0] == 4:
                time.sleep(1.05)  # a second on: this tick sends a status
            if n > 1:
                others = crew_tick(n, pose.frame).dancers[1:]
                pose.crew = (pose, *others)
            output(pose, engine)

    eng.outputs.append(crewed)
    try:
        eng.run_offline(10)
    finally:
        osc.close()
    seq = [(a, p) for a, p in peer.decoded() if not a.startswith("/livedance/p")]
    peer.close(0.3)
    names = [a for a, _ in seq]
    crew = [(i, p) for i, (a, p) in enumerate(seq) if a == "/livedance/crew"]
    frames = [i for i, a in enumerate(names) if a == "/livedance/frame"]
    status = [i for i, a in enumerate(names) if a == "/livedance/status"]
    # Three bundles a dancer, each opening with the frame: 3, 9, 9, 9, 3 a tick.
    assert len(frames) == 3 + 3 * 9 + 3 and len(status) == 2
    tick = [frames[i] for i in (0, 3, 12, 21, 30)]  # where each tick's bundles start
    assert [p for _, p in crew] == [[3], [3], [1]]
    first, again, end = (i for i, _ in crew)
    assert tick[0] < status[0] < first < tick[1]  # tick 1's status (solo: no crew), then
    # the crew's size before its first tick
    assert tick[3] < status[1] < again < tick[4]  # after tick 4's status, for late joiners
    assert again < end < tick[4]  # before tick 5, solo again


def test_a_crew_of_8_encodes_without_lasting_allocation_and_little_transient():
    enc = PoseEncoder("core", dancers=8)
    ticks = [crew_tick(8, f) for f in range(30)]
    for t in ticks:
        enc.encode(t)
    tracemalloc.start()
    try:
        for t in ticks:
            enc.encode(t)
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        for t in ticks:
            enc.encode(t)
        now, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # 24 bundles of 8 dancers: a per-bundle gather would copy ~10 kB a tick; the tick's
    # one gather and one scatter of big-endian floats copy nothing on the heap.
    assert now - base <= 0 and peak - base < 2048, (now - base, peak - base)
