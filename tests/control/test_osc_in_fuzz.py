"""The control port under attack: packets that wedge python-osc's parser and server, and
random, truncated and oversized datagrams, sent to a running show. The show keeps its
60 FPS stream (counted by liblo's oscdump, an independent receiver), exits on time, keeps
its thread count bounded, and the take recorded meanwhile is complete."""

import json
import os
import socket
import struct
import subprocess
import time

import numpy as np
import pytest
from helpers import livedance_cmd

from livedance.osc.parse import OscParseError, parse_datagram


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _osc_string(s: str) -> bytes:
    b = s.encode() + b"\0"
    return b + b"\0" * (-len(b) % 4)


def _message(address: str, tags: str = "", *packed: bytes) -> bytes:
    return _osc_string(address) + _osc_string("," + tags) + b"".join(packed)


def attacks() -> list[bytes]:
    rng = np.random.default_rng(0)
    freeze = _message("/livedance/ctl/energy", "f", struct.pack(">f", 0.5))
    negative = b"#bundle\0" + struct.pack(">Qi", 1, -4) + b"abcd"
    hour = (int(time.time()) + 2208988800 + 3600) << 32
    future = b"#bundle\0" + struct.pack(">Q", hour) + struct.pack(">i", len(freeze)) + freeze
    deep = freeze
    for _ in range(1500):
        deep = b"#bundle\0" + struct.pack(">Qi", 1, len(deep)) + deep
    out = [negative] * 50 + [future] * 300 + [deep] * 300
    out += [
        rng.integers(0, 256, int(rng.integers(1, 400)), dtype=np.uint8).tobytes()
        for _ in range(300)
    ]
    out += [freeze[:k] for k in range(1, len(freeze))] * 10  # truncated
    out += [b"#bundle\0" + b"\xff" * 60000]  # oversized and nonsense
    return out


def test_bounded_decoder_refuses_each_attack_and_reads_good_packets():
    negative, future, deep = attacks()[0], attacks()[60], attacks()[400]
    with pytest.raises(OscParseError, match="size -4"):
        parse_datagram(negative)
    with pytest.raises(OscParseError, match="nested deeper"):
        parse_datagram(deep)
    (m,) = parse_datagram(future)  # read at once, its timetag reported, nothing sleeps
    assert m.address == "/livedance/ctl/energy" and m.args == (0.5,) and m.timetag > 1
    msg = _message(
        "/a",
        "ifsTb",
        struct.pack(">i", -3),
        struct.pack(">f", 1.5),
        _osc_string("hé"),
        struct.pack(">i", 3) + b"xyz\0",
    )
    two = (
        b"#bundle\0"
        + struct.pack(">Q", 1)
        + struct.pack(">i", len(msg))
        + msg
        + struct.pack(">i", len(msg))
        + msg
    )
    got = parse_datagram(two)
    assert [(g.address, g.args) for g in got] == [("/a", (-3, 1.5, "hé", True, b"xyz"))] * 2
    for bad in (b"/a\0\0,i\0\0\0\0", b"/a\0\0,q\0\0", b"abc", b"/a\0\0,s\0\0abcd"):
        with pytest.raises(OscParseError):
            parse_datagram(bad)


@pytest.mark.requires("liblo")
def test_attacked_control_port_leaves_the_show_running(tiny_model, tmp_path):
    out_port, ctl_port = _free_port(), _free_port()
    # oscdump writes to a file: a pipe nobody reads would fill and stall it.
    dump_file = (tmp_path / "oscdump.txt").open("w")
    dump = subprocess.Popen(
        ["oscdump", "-L", str(out_port)], stdout=dump_file, stderr=subprocess.DEVNULL
    )
    duration = 8.0
    show = subprocess.Popen(
        livedance_cmd(
            "run",
            "--input",
            "demo:house",
            "--model",
            str(tiny_model),
            "--no-window",
            "-q",
            "--duration",
            str(duration),
            "--record",
            str(tmp_path / "rec"),
            "--osc",
            f"127.0.0.1:{out_port}/core",
            "--set",
            f"osc.control_port={ctl_port}",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t0 = time.monotonic()
    try:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        packets = attacks()
        # Wait until the show's control port is bound (the show is up), then attack.
        while time.monotonic() - t0 < 60:
            probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                probe.bind(("127.0.0.1", ctl_port))
            except OSError:
                break
            finally:
                probe.close()
            time.sleep(0.1)
        threads = []
        for k, p in enumerate(packets):
            sock.sendto(p, ("127.0.0.1", ctl_port))
            if k % 50 == 0:
                threads.append(len(os.listdir(f"/proc/{show.pid}/task")))
                time.sleep(0.02)
        sock.close()
        out, err = show.communicate(timeout=duration + 60)
        elapsed = time.monotonic() - t0
    finally:
        if show.poll() is None:
            show.kill()
        time.sleep(0.5)
        dump.terminate()
        dump.wait(timeout=10)
        dump_file.close()
        dumped = (tmp_path / "oscdump.txt").read_text()
    assert show.returncode == 0, err[-2000:]
    assert elapsed < duration + 45  # exits on time (start-up included)
    assert max(threads) < 40  # no thread per packet
    assert len(err) < 20000  # logged at most once a second, not a line per packet
    take = tmp_path / "rec" / "take-001"
    meta = json.loads((take / "session.json").read_text())
    assert meta["complete"]
    # Every frame the engine ticked reached the independent receiver: 3 bundles a tick
    # (torso, arms, legs) each open with /livedance/frame. Counted against the engine's
    # own record of what it sent, not a fixed rate.
    frames = sum(" /livedance/frame " in ln for ln in dumped.splitlines())
    from livedance.record.session import open_session

    poses = len(open_session(take).poses)
    assert poses > 0.5 * 60 * duration
    assert frames >= 0.98 * 3 * poses
