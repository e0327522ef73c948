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
| /livedance/ctl/groove | f 0..0.8 | beat accent depth (0 = the model's own timing) |
| /livedance/ctl/vigour | f -2..3 | how lively a model with a vigour input is asked to dance |
| /livedance/ctl/camera | s front/three_quarter/orbit/top | camera preset |
| /livedance/ctl/orbit | f -3.14..3.14 | extra camera azimuth (radians) |
| /livedance/ctl/theme | s name | colour theme |
| /livedance/ctl/avatar | s name | mannequin, mannequin-female, capsules or a .glb/.gltf/.vrm |
| /livedance/ctl/dimmer | f 0..1 | master dimmer |
| /livedance/ctl/blackout, hud, beat_accents | i 0/1 | switches |
| /livedance/ctl/trail_length | i 0..600 | motion trail length (frames) |
| /livedance/ctl/keystone | ffffffff | corner-pin x y: bottom-left, -right, top-right, -left |
| /livedance/ctl/formation | s line/arc/v/circle/facing | a crew's formation (they walk there) |
| /livedance/ctl/role | s unison/canon/free | a crew's role |
| /livedance/ctl/dancer/K/style, seed | s name | dancer K's style or seed ("" style: the show's) |
| /livedance/ctl/dancer/K/vigour, energy | f | dancer K's vigour (added) and energy (times) |
| /livedance/ctl/dancer/K/reseed | (none) | re-seed dancer K |
| /livedance/ctl/<action> | (none) | an action (below) |

Actions: next_seed, prev_seed, next_style, prev_style, freeze_toggle, blackout_toggle,
next_camera, next_theme, next_avatar, record_start, record_stop, record_toggle, tap_tempo,
next_formation, next_role.
"""

from __future__ import annotations

import errno
import ipaddress
import logging
import socket
import threading
from typing import Any

from livedance.control.params import ACTIONS, PARAMS, ShowControl
from livedance.errors import ConfigError, LivedanceError
from livedance.osc.parse import MAX_MESSAGES, OscParseError, parse_messages
from livedance.resource import Closing
from livedance.throttle import RateLimiter, ThrottledLog

log = logging.getLogger(__name__)


def check_bind_host(host: str) -> str:
    """The control port's bind address, validated: empty is an error (it would mean every
    interface); an address beyond loopback is allowed as an explicit choice, with a
    warning naming it."""
    host = host.strip()
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not host:
        raise ConfigError(
            "[osc] control_host: empty; give 127.0.0.1 (this machine only) or, "
            "as an explicit choice, 0.0.0.0 (every interface) or one address"
        )
    if host == "localhost":
        return "127.0.0.1"
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise ConfigError(
            f"[osc] control_host: {host!r} is not an IP address (e.g. 127.0.0.1, 0.0.0.0, ::1)"
        ) from None
    # An IPv4-mapped IPv6 address (::ffff:a.b.c.d) binds the IPv4 address it maps:
    # ::ffff:0.0.0.0 is every IPv4 interface, ::ffff:127.0.0.1 this machine only.
    v4 = ip.ipv4_mapped if isinstance(ip, ipaddress.IPv6Address) else None
    if not (v4 or ip).is_loopback:
        if v4 is not None:
            where = "every IPv4 interface" if v4.is_unspecified else f"the interface with {v4}"
        else:
            where = "every interface" if ip.is_unspecified else f"the interface with {host}"
        log.warning(
            "OSC control listens on %s (%s): anyone who can reach this machine can "
            "steer the show; use [osc] control_allow to limit senders",
            host,
            where,
        )
    return host


class ControlServer(Closing):
    """The control port: one thread reading datagrams from its own socket. The sender is
    checked against the allow-list before a byte is parsed, each sender is rate-limited by
    the OSC messages it sends (a bundle of 256 counts 256; what is past its allowance is
    not even decoded), datagrams are decoded by the bounded decoder (`livedance.osc.parse`:
    sizes, element lengths and nesting checked; never recursive), and bundle timetags are
    honoured by executing on arrival (a control is always wanted now; nothing sleeps on a
    timetag). A bad datagram or message is counted and dropped, each kind logged at most
    once a second."""

    # Messages a second a sender may send, on average, and at once: room for a controller
    # sending a dozen faders every frame at 60 Hz; a flood costs the show RATE messages a
    # second of work, whatever it sends.
    RATE = 1000.0
    BURST = 2000.0

    def __init__(
        self,
        controls: Any,
        port: int,
        host: str = "127.0.0.1",
        allow: list[str] | None = None,
        seeds: list[str] | None = None,
        max_stride: int = 20,
        show: ShowControl | None = None,
    ) -> None:
        self.controls = controls
        self.show = show or ShowControl(controls, None, seeds, max_stride)
        self.allow = set(allow or [])
        self.ignored = 0  # well-formed messages refused (unknown, out of range, sender)
        self.applied = 0
        self.rejected = 0  # datagrams dropped whole: malformed, oversized, rate-limited
        self.limited = 0  # datagrams cut or dropped by the message rate limit
        self.future_timetags = 0  # bundles timed for later, executed on arrival
        self.limiter = RateLimiter(self.RATE, self.BURST)
        self._warn = ThrottledLog(log)
        self._stop = threading.Event()
        host = check_bind_host(host)
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise LivedanceError(
                    f"OSC control port {host}:{port} is already in use; "
                    "choose another with --set osc.control_port=N"
                ) from None
            raise LivedanceError(
                f"cannot listen for OSC control on {host}:{port}: {exc.strerror or exc}"
            ) from None
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.thread = threading.Thread(
            target=self._serve, daemon=True, name="livedance-osc-control"
        )

    def start(self) -> ControlServer:
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=2)
        self.sock.close()

    close = stop

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, client = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            try:
                self.feed(data, client)
            except Exception:  # noqa: BLE001 - nothing a packet does may stop the port
                self._drop("handler failed", client, exc_info=True)

    def feed(self, data: bytes, client: tuple) -> None:
        """One datagram from `client` (host, port, ...)."""
        if self.allow and client[0] not in self.allow:
            self.ignored += 1
            return self._drop(f"sender {client[0]} is not in the allow-list", client)
        sender = client[0]
        allowed = self.limiter.available(sender)
        if allowed < 1:
            self.limited += 1  # (at least one message: not decoded, not counted further)
            return self._drop("rate limit", client)
        try:
            msgs, more = parse_messages(data, min(allowed, MAX_MESSAGES + 1))
        except OscParseError as exc:
            self.limiter.take(sender, 1)  # a malformed datagram costs its sender too
            return self._drop(str(exc), client)
        if len(msgs) > MAX_MESSAGES:
            self.limiter.take(sender, len(msgs))
            return self._drop(f"more than {MAX_MESSAGES} messages in one datagram", client)
        self.limiter.take(sender, len(msgs))
        if more:  # past the sender's allowance: the rest of the bundle is dropped
            self.limited += 1
            self._warn(
                "limit",
                "OSC control: %s sends more than %d messages a second; the rest of a "
                "bundle was dropped (%d datagrams cut or dropped so far)",
                sender,
                int(self.RATE),
                self.limited,
            )
        for m in msgs:
            if m.timetag > 1:
                self.future_timetags += 1
            if m.address.startswith("/livedance/ctl/"):
                self._handle(client, m.address, *m.args)
            else:
                self._reject(m.address, "unknown address")

    def _drop(self, why: str, client: tuple, exc_info: bool = False) -> None:
        self.rejected += 1
        self._warn(
            "drop",
            "OSC control: dropped a datagram from %s (%s); %d dropped so far",
            client[0],
            why,
            self.rejected,
            exc_info=exc_info,
        )

    def _reject(self, addr: str, why: str) -> None:
        self.ignored += 1  # a flood of bad controls must not flood the log
        self._warn(
            "reject", "ignored OSC control %s: %s (%d ignored so far)", addr[:80], why, self.ignored
        )

    def _handle(self, client: tuple, addr: str, *args: Any) -> None:
        parts = addr.split("/")[3:]  # (after /livedance/ctl/)
        name = parts[-1]
        try:
            if parts[0] == "dancer":
                if len(parts) != 3:
                    return self._reject(addr, "expected /livedance/ctl/dancer/K/<setting>")
                if name == "reseed":
                    if len(args) > 1 or (args and args[0] not in (0, 1)):
                        raise ValueError("reseed: an action takes no argument (or 1)")
                    if not args or args[0] == 1:
                        self.show.set_dancer(parts[1], "reseed")
                else:
                    if len(args) != 1:
                        raise ValueError(
                            f"dancer {parts[1]} {name}: expected one value, got {args!r}"
                        )
                    self.show.set_dancer(parts[1], name, args[0])
            elif len(parts) != 1:
                return self._reject(addr, "unknown control")
            elif name == "keystone":
                if len(args) != 8 or not all(
                    isinstance(a, (int, float)) and not isinstance(a, bool) for a in args
                ):
                    raise ValueError(f"keystone: expected 8 numbers, got {args!r}")
                self.show.set_keystone(args)
            elif name in ACTIONS or name == "reseed":
                if len(args) > 1 or (args and args[0] not in (0, 1)):
                    raise ValueError(f"{name}: an action takes no argument (or 1), got {args!r}")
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
