"""The control port's limits, through real UDP sockets: the rate limit counts messages
inside bundles, not datagrams (a 256-message bundle spends 256), so a flood costs the
show at most RATE messages a second; the warnings about it are a line a second; an
IPv4-mapped bind address is named for the IPv4 interface it binds."""

import logging
import socket
import struct
import time

from helpers import wait_until

from livedance.control.osc_in import ControlServer, check_bind_host
from livedance.engine.runner import Controls


def _osc_string(s: str) -> bytes:
    b = s.encode() + b"\0"
    return b + b"\0" * (-len(b) % 4)


def energy(v: float) -> bytes:
    return _osc_string("/livedance/ctl/energy") + _osc_string(",f") + struct.pack(">f", v)


def bundle(msgs: list[bytes]) -> bytes:
    return (
        b"#bundle\0" + struct.pack(">Q", 1) + b"".join(struct.pack(">i", len(m)) + m for m in msgs)
    )


def test_the_rate_limit_counts_messages_inside_bundles(caplog):
    srv = ControlServer(Controls(), 0).start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        b = bundle([energy(0.5 + i / 1000) for i in range(256)])
        with caplog.at_level(logging.WARNING, "livedance.control.osc_in"):
            t0 = time.monotonic()
            for _ in range(40):  # 10,240 messages in well under a second
                sock.sendto(b, ("127.0.0.1", srv.port))
            assert wait_until(lambda: srv.applied + srv.ignored >= srv.BURST, timeout=10)
            time.sleep(0.3)
            elapsed = time.monotonic() - t0
        # What passed: the burst and what the rate refilled meanwhile, never 10,240.
        assert srv.BURST <= srv.applied <= srv.BURST + srv.RATE * elapsed + 256
        assert srv.limited >= 1
        lines = [r.getMessage() for r in caplog.records]
        assert 1 <= len(lines) <= 2 * (elapsed + 1) + 2, lines  # a line a second per kind
    finally:
        sock.close()
        srv.stop()


def test_an_ipv4_mapped_bind_address_is_named_for_what_it_binds(caplog):
    with caplog.at_level(logging.WARNING, "livedance.control.osc_in"):
        assert check_bind_host("::ffff:0.0.0.0") == "::ffff:0.0.0.0"
        assert check_bind_host("::ffff:127.0.0.1") == "::ffff:127.0.0.1"  # loopback: quiet
        check_bind_host("::ffff:10.1.2.3")
        check_bind_host("::")
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 3
    assert "(every IPv4 interface)" in lines[0] and "interface with ::ffff" not in lines[0]
    assert "(the interface with 10.1.2.3)" in lines[1]
    assert "(every interface)" in lines[2]


def test_a_server_bound_to_the_mapped_any_address_hears_ipv4():
    c = Controls()
    srv = ControlServer(c, 0, host="::ffff:0.0.0.0").start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.sendto(energy(1.25), ("127.0.0.1", srv.port))
        assert wait_until(lambda: srv.applied == 1)
        assert c.energy == 1.25
    finally:
        sock.close()
        srv.stop()
