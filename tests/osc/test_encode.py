import socket
import subprocess
import time

import numpy as np
import pytest
from helpers import udp_port_taken, wait_until
from pythonosc.osc_bundle import OscBundle

from livedance.engine.pose import Pose
from livedance.motion.skeleton import SMPL_JOINT_NAMES
from livedance.osc.encode import MAX_DATAGRAM, PoseEncoder, message
from livedance.osc.sender import parse_target


def _pose(frame, seconds, phase, pos, quats, trans, euler=None):
    return Pose(frame, pos, quats, trans, euler, False, seconds, phase)


RNG = np.random.default_rng(0)
POS = RNG.normal(size=(24, 3)).astype(np.float32)
Q = RNG.normal(size=(24, 4))
Q /= np.linalg.norm(Q, axis=1, keepdims=True)
EUL = RNG.uniform(-180, 180, size=(24, 3))
TRANS = np.array([0.5, 0.9, -0.25])


def parse(datagrams):
    return [(m.address, list(m.params)) for d in datagrams for m in OscBundle(bytes(d))]


def test_core_profile_schema_and_values():
    dg = PoseEncoder("core").encode(_pose(42, 1.5, 0.25, POS, Q, TRANS))
    assert len(dg) == 3 and all(len(d) <= MAX_DATAGRAM for d in dg)
    msgs = parse(dg)
    frames = [p for a, p in msgs if a == "/livedance/frame"]
    assert len(frames) == 3 and frames[0][0] == 42 and frames[0][1:] == pytest.approx([1.5, 0.25])
    by = dict(msgs)
    assert by["/livedance/p1/root/trans"] == pytest.approx(TRANS)
    for j, name in enumerate(SMPL_JOINT_NAMES):
        assert by[f"/livedance/p1/{name}/pos"] == pytest.approx(POS[j], abs=1e-6)
        assert by[f"/livedance/p1/{name}/rot"] == pytest.approx(Q[j], abs=1e-6)
    # Each bundle opens with the frame message; only i/f types, <= 4 arguments.
    for d in dg:
        first = next(iter(OscBundle(bytes(d))))
        assert first.address == "/livedance/frame"
    assert all(len(p) <= 4 for a, p in msgs)


def test_td_and_packed_profiles():
    dg = PoseEncoder("td").encode(_pose(1, 0.0, 0.0, POS, Q, TRANS, EUL))
    assert all(len(d) <= MAX_DATAGRAM for d in dg)
    counts = [len(list(OscBundle(bytes(d)))) for d in dg]
    assert max(counts) <= 40 and sum(counts) == 24 * 6
    by = dict(parse(dg))
    j = SMPL_JOINT_NAMES.index("left_wrist")
    assert by["/livedance/p1/left_wrist:ty"] == pytest.approx([POS[j, 1]], abs=1e-6)
    assert by["/livedance/p1/left_wrist:rz"] == pytest.approx([EUL[j, 2]], abs=1e-4)
    (packed,) = PoseEncoder("packed").encode(_pose(3, 0.05, 0.5, POS, Q, TRANS))
    by = dict(parse([packed]))
    assert len(packed) <= MAX_DATAGRAM
    assert by["/livedance/p1/pos"] == pytest.approx(POS.reshape(-1), abs=1e-6)
    assert by["/livedance/p1/rot"] == pytest.approx(Q.reshape(-1), abs=1e-6)


def test_encoding_reuses_buffers():
    enc = PoseEncoder("core")
    a = enc.encode(_pose(1, 0, 0, POS, Q, TRANS))
    b = enc.encode(_pose(2, 0, 0, POS * 2, Q, TRANS))
    assert a[0] is b[0]  # prebuilt templates filled in place, no per-frame building
    assert dict(parse(b))["/livedance/p1/pelvis/pos"] == pytest.approx(POS[0] * 2, abs=1e-6)


def test_event_messages_match_python_osc():
    from pythonosc.osc_message_builder import OscMessageBuilder

    b = OscMessageBuilder("/livedance/beat")
    b.add_arg(12, "i")
    b.add_arg(124.5, "f")
    assert message("/livedance/beat", "if", (12, 124.5)) == b.build().dgram


@pytest.mark.requires("liblo")
def test_independent_receiver_oscdump_reads_the_stream():
    port = 9471
    proc = subprocess.Popen(["oscdump", "-L", str(port)], stdout=subprocess.PIPE, text=True)
    try:
        assert wait_until(lambda: udp_port_taken(port), 10)  # oscdump listens
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for d in PoseEncoder("core").encode(_pose(7, 0.5, 0.25, POS, Q, TRANS)):
            sock.sendto(d, ("127.0.0.1", port))
        sock.sendto(message("/livedance/beat", "if", (3, 120.0)), ("127.0.0.1", port))
        time.sleep(0.5)
    finally:
        proc.terminate()
        out = proc.communicate(timeout=5)[0]
    lines = [ln.split(" ", 1)[1] for ln in out.splitlines() if " " in ln]
    assert "/livedance/frame iff 7 0.500000 0.250000" in lines
    assert "/livedance/beat if 3 120.000000" in lines
    assert sum(ln.startswith("/livedance/p1/") for ln in lines) == 24 * 2 + 1


def test_parse_target():
    t = parse_target("10.0.0.5:7000/td")
    assert (t.host, t.port, t.profile) == ("10.0.0.5", 7000, "td")
    assert parse_target("localhost:9000").profile == "core"
    assert parse_target("h:1:packed").profile == "packed"
    from livedance.errors import ConfigError

    with pytest.raises(ConfigError, match="port 'x' is not a number"):
        parse_target("host:x")
    with pytest.raises(ConfigError, match="PROFILE one of core, td, packed"):
        parse_target("host:1:wat")


def test_ipv6_targets_parse_and_receive():
    t = parse_target("[::1]:9000/td")
    assert (t.host, t.port, t.profile) == ("::1", 9000, "td")
    assert parse_target("[fe80::1]:7000").profile == "core"
    from livedance.osc.sender import OscOut

    rx = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM)
    rx.bind(("::1", 0))
    rx.settimeout(5)
    out = OscOut([parse_target(f"[::1]:{rx.getsockname()[1]}")])
    try:
        out.send_event("/livedance/beat", "if", (3, 120.0))
        assert rx.recv(1500) == message("/livedance/beat", "if", (3, 120.0))
    finally:
        out.close()
        rx.close()
