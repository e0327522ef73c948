"""OSC control in: /livedance/ctl/... on its own UDP port, bound to 127.0.0.1 unless the
config says otherwise, with an optional allow-list of sender addresses. Every value is
type- and range-checked before it touches the engine; anything else is logged and
ignored.

| address | args | effect |
|---|---|---|
| /livedance/ctl/reseed | (none) or i | restart from the current seed motion |
| /livedance/ctl/freeze | i 0/1 | hold the current pose |
| /livedance/ctl/seed | s name | switch to a named seed motion (and reseed) |
| /livedance/ctl/stride | i 1..20 | predicted frames kept per model step |
| /livedance/ctl/latency_offset_ms | f -1000..1000 | user latency offset |
| /livedance/ctl/energy | f 0..2 | motion energy (rotation scale from rest) |
"""

from __future__ import annotations

import errno
import logging
import threading
from typing import Any

from livedance.errors import LivedanceError

log = logging.getLogger(__name__)


class ControlServer:
    def __init__(self, controls: Any, port: int, host: str = "127.0.0.1",
                 allow: list[str] | None = None, seeds: list[str] | None = None,
                 max_stride: int = 20) -> None:
        from pythonosc.dispatcher import Dispatcher
        from pythonosc.osc_server import ThreadingOSCUDPServer

        self.controls = controls
        self.allow = set(allow or [])
        self.seeds = set(seeds or [])
        self.max_stride = max_stride
        self.ignored = 0
        self.applied = 0
        d = Dispatcher()
        d.map("/livedance/ctl/*", self._handle, needs_reply_address=True)
        d.set_default_handler(self._unknown, needs_reply_address=True)
        try:
            self.server = ThreadingOSCUDPServer((host, port), d)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise LivedanceError(f"OSC control port {host}:{port} is already in use; "
                                     "choose another with --set osc.control_port=N") from None
            raise LivedanceError(f"cannot listen for OSC control on {host}:{port}: {exc}"
                                 ) from None
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True,
                                       name="livedance-osc-control")

    def start(self) -> ControlServer:
        self.thread.start()
        return self

    def stop(self) -> None:
        self.server.shutdown()
        self.server.server_close()

    def _reject(self, addr: str, why: str) -> None:
        self.ignored += 1
        log.warning("ignored OSC control %s: %s", addr, why)

    def _unknown(self, client: tuple, addr: str, *args: Any) -> None:
        self._reject(addr, "unknown address")

    def _handle(self, client: tuple, addr: str, *args: Any) -> None:
        if self.allow and client[0] not in self.allow:
            return self._reject(addr, f"sender {client[0]} is not in the allow-list")
        name = addr.rsplit("/", 1)[-1]
        c = self.controls

        def number(lo: float, hi: float, integer: bool = False) -> float | None:
            if len(args) != 1 or isinstance(args[0], (str, bytes, bool)) or not isinstance(
                    args[0], (int, float)):
                self._reject(addr, f"expected one number, got {args!r}")
                return None
            v = args[0]
            if integer and int(v) != v or not lo <= v <= hi:
                self._reject(addr, f"{v!r} is outside {lo:g}..{hi:g}")
                return None
            return v

        if name == "reseed":
            c.reseed = True
        elif name == "freeze":
            v = number(0, 1, integer=True)
            if v is None:
                return
            c.freeze = bool(v)
        elif name == "seed":
            if len(args) != 1 or not isinstance(args[0], str) or (
                    self.seeds and args[0] not in self.seeds):
                return self._reject(addr, f"expected a seed name ({', '.join(sorted(self.seeds))})")
            c.seed_name, c.reseed = args[0], True
        elif name == "stride":
            v = number(1, self.max_stride, integer=True)
            if v is None:
                return
            c.stride = int(v)
        elif name == "latency_offset_ms":
            v = number(-1000, 1000)
            if v is None:
                return
            c.latency_offset_ms = float(v)
        elif name == "energy":
            v = number(0, 2)
            if v is None:
                return
            c.energy = float(v)
        else:
            return self._reject(addr, "unknown control")
        self.applied += 1
