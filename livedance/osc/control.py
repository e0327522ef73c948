"""OSC control in: /livedance/ctl/... on its own UDP port, bound to 127.0.0.1 unless the
config says otherwise, with an optional allow-list of sender addresses. Every value is
type- and range-checked (livedance/control/params.py) before it touches the engine or the
stage; anything else is logged and ignored.

| address | args | effect |
|---|---|---|
| /livedance/ctl/reseed | (none) or i | restart from the current seed motion |
| /livedance/ctl/freeze | i 0/1 | hold the current pose |
| /livedance/ctl/seed | s name | switch to a named seed motion (and reseed) |
| /livedance/ctl/style | s name | dance style of a styled model (crossfades) |
| /livedance/ctl/stride | i 0..20 | predicted frames kept per model step (0 = self-tuning) |
| /livedance/ctl/latency_offset_ms | f -1000..1000 | user latency offset |
| /livedance/ctl/energy | f 0..2 | motion energy (rotation scale from rest) |
| /livedance/ctl/camera | s front/three_quarter/orbit/top | camera preset |
| /livedance/ctl/orbit | f -3.14..3.14 | extra camera azimuth (radians) |
| /livedance/ctl/theme | s name | colour theme |
| /livedance/ctl/dimmer | f 0..1 | master dimmer |
| /livedance/ctl/blackout, hud, beat_accents | i 0/1 | switches |
| /livedance/ctl/trail_length | i 0..600 | motion trail length (frames) |
| /livedance/ctl/keystone | ffffffff | corner-pin x y: bottom-left, -right, top-right, -left |
| /livedance/ctl/<action> | (none) | an action (below) |

Actions: next_seed, prev_seed, next_style, prev_style, freeze_toggle, blackout_toggle,
next_camera, next_theme, record_start, record_stop, record_toggle, tap_tempo.
"""

from __future__ import annotations

import errno
import logging
import threading
from typing import Any

from livedance.control.params import ACTIONS, PARAMS, ShowControl
from livedance.errors import LivedanceError

log = logging.getLogger(__name__)


class ControlServer:
    def __init__(self, controls: Any, port: int, host: str = "127.0.0.1",
                 allow: list[str] | None = None, seeds: list[str] | None = None,
                 max_stride: int = 20, show: ShowControl | None = None) -> None:
        from pythonosc.dispatcher import Dispatcher
        from pythonosc.osc_server import ThreadingOSCUDPServer

        self.controls = controls
        self.show = show or ShowControl(controls, None, seeds, max_stride)
        self.allow = set(allow or [])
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
        try:
            if name == "keystone":
                if len(args) != 8 or not all(isinstance(a, (int, float)) and
                                             not isinstance(a, bool) for a in args):
                    raise ValueError(f"keystone: expected 8 numbers, got {args!r}")
                self.show.set_keystone(args)
            elif name in ACTIONS or name == "reseed":
                if len(args) > 1 or (args and args[0] not in (0, 1)):
                    raise ValueError(f"{name}: an action takes no argument (or 1), got "
                                     f"{args!r}")
                if not args or args[0] == 1:
                    self.show.action(name)
            elif name in PARAMS:
                if len(args) != 1:
                    raise ValueError(f"{name}: expected one value, got {args!r}")
                self.show.set(name, args[0])
            else:
                return self._reject(addr, "unknown control")
        except ValueError as exc:
            return self._reject(addr, str(exc))
        self.applied += 1
