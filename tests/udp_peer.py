"""A UDP peer for tests: a real socket on 127.0.0.1 that keeps every datagram it gets, in
order, with its arrival time; `messages` decodes them with python-osc (an OSC reader
independent of our encoder)."""

import socket
import threading
import time

from pythonosc.osc_bundle import OscBundle
from pythonosc.osc_message import OscMessage


class UdpPeer:
    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # A large buffer, forced past rmem_max where we may (root): a slow, busy machine
        # must not drop what the show sent while this thread waits for the GIL.
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUFFORCE, 16 << 20)
        except (OSError, AttributeError):
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.data: list[bytes] = []
        self.times: list[float] = []
        self.last = time.monotonic()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                d = self.sock.recv(65536)
            except TimeoutError:
                continue
            self.last = time.monotonic()
            self.times.append(self.last)
            self.data.append(d)

    def decoded(self, since: float = 0.0) -> list[tuple[str, list]]:
        """(address, params) of every OSC message received at or after `since`
        (monotonic), in order."""
        return [(a, p) for _, a, p in self.timed(since)]

    def timed(self, since: float = 0.0) -> list[tuple[float, str, list]]:
        """(arrival time, address, params) of every OSC message since `since`, in order."""
        out = []
        for t, d in zip(list(self.times), list(self.data), strict=False):
            if t < since:
                continue
            msgs = list(OscBundle(d)) if OscBundle.dgram_is_bundle(d) else [OscMessage(d)]
            out += [(t, m.address, list(m.params)) for m in msgs]
        return out

    def messages_with_time(self, since: float = 0.0, address: str | None = None) -> list:
        """(arrival time, params) of every message to `address` since `since`."""
        return [(t, p) for t, a, p in self.timed(since) if address is None or a == address]

    def messages(self, since: float = 0.0, address: str | None = None) -> list[list]:
        """Params of every OSC message received at or after `since` (monotonic)."""
        return [p for a, p in self.decoded(since) if address is None or a == address]

    def addresses(self, prefix: str) -> list[str]:
        return [a for a, _ in self.decoded() if a.startswith(prefix)]

    def close(self, quiet_s: float = 0.0) -> list[bytes]:
        """Stop after `quiet_s` without a datagram; returns all datagrams received."""
        while time.monotonic() - self.last < quiet_s:
            time.sleep(0.1)
        self._stop.set()
        self.thread.join()
        self.sock.close()
        return self.data
