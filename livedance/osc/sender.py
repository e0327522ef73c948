"""OSC out over UDP to any number of targets, each with a profile.

A target that cannot be resolved or reached is reported and skipped; the show goes on.
Each profile's datagrams are encoded once per frame and sent to all its targets from one
non-blocking socket.

A crew: core, td and packed targets get every dancer; a VMC receiver takes one avatar, so
a vmc target names its dancer (`HOST:PORT:vmc?dancer=K`, default 1) and a crew's VMC needs
one target (one port) per dancer. A target whose dancer the show does not have is refused
by `check_crew` (at the start, where the crew's size is known) and, should a tick still
bring a smaller crew, gets nothing while that lasts, with a warning every few seconds.
"""

from __future__ import annotations

import logging
import socket
import threading
from dataclasses import dataclass

from livedance.config import MAX_DANCERS
from livedance.engine.pose import Pose
from livedance.errors import ConfigError
from livedance.osc.encode import PROFILES, PoseEncoder, message
from livedance.resource import Closing
from livedance.throttle import ThrottledLog

log = logging.getLogger(__name__)


@dataclass
class Target:
    host: str
    port: int
    profile: str = "core"
    addr: tuple | None = None  # resolved socket address, None if unresolvable
    errors: int = 0
    dancer: int = 1  # vmc: which dancer of a crew this receiver's avatar is (1-based)
    spec: str = ""  # as given (messages name the target by it)

    def __post_init__(self) -> None:
        if not self.spec:
            self.spec = f"{self.host}:{self.port}:{self.profile}"


def _options(spec: str, query: str) -> int:
    """The dancer of a target's `?dancer=K` (the only option)."""
    dancer = None
    for item in query.split("&"):
        key, eq, value = item.partition("=")
        key = key.strip()
        if key != "dancer" or not eq:
            raise ConfigError(
                f"OSC target {spec!r}: unknown option {item!r} (the one option is dancer=K, "
                f"K = 1..{MAX_DANCERS})"
            )
        if dancer is not None:
            raise ConfigError(f"OSC target {spec!r}: dancer= given twice")
        try:
            dancer = int(value.strip())
        except ValueError:
            raise ConfigError(
                f"OSC target {spec!r}: dancer {value!r} is not a number (expected 1..{MAX_DANCERS})"
            ) from None
        if not 1 <= dancer <= MAX_DANCERS:
            raise ConfigError(
                f"OSC target {spec!r}: dancer {dancer} is out of range (a crew has dancers "
                f"1..{MAX_DANCERS})"
            )
    assert dancer is not None
    return dancer


def parse_target(spec: str, default_profile: str = "core") -> Target:
    """HOST:PORT, HOST:PORT:PROFILE or HOST:PORT/PROFILE; an IPv6 host in brackets
    ([::1]:9000/td); a vmc target may name its dancer of a crew: HOST:PORT:vmc?dancer=K."""
    s, q, query = spec.strip().partition("?")
    s = s.replace("/", ":")
    host6 = None
    if s.startswith("["):  # IPv6: [addr]:port[:profile]
        end = s.find("]")
        if end < 0:
            raise ConfigError(f"OSC target {spec!r}: no ']' after the IPv6 address")
        host6, s = s[1:end], "h" + s[end + 1 :]
    parts = s.rsplit(":", 2) if s.count(":") >= 2 else s.rsplit(":", 1)
    if len(parts) == 3 and parts[2] in PROFILES:
        host, port, profile = parts
    elif len(parts) == 2:
        (host, port), profile = parts, default_profile
    else:
        raise ConfigError(
            f"OSC target {spec!r}: expected HOST:PORT[:PROFILE] with PROFILE "
            f"one of {', '.join(PROFILES)}"
        )
    try:
        port_n = int(port)
    except ValueError:
        raise ConfigError(f"OSC target {spec!r}: port {port!r} is not a number") from None
    if host6 is not None:
        host = host6
    if not 1 <= port_n <= 65535 or not host:
        raise ConfigError(f"OSC target {spec!r}: expected a host and a port 1-65535")
    dancer = 1
    if q:
        dancer = _options(spec, query)
        if profile != "vmc":
            raise ConfigError(
                f"OSC target {spec!r}: dancer= is for the vmc profile (one avatar per "
                f"receiver); {profile} sends every dancer of a crew as /livedance/pK/..."
            )
    return Target(host, port_n, profile, dancer=dancer, spec=spec.strip())


class OscOut(Closing):
    """`dancers`: the crew size the encoders are prepared for (their buffers built at the
    start, not on a tick); a larger crew still goes out (the encoders grow once)."""

    def __init__(self, targets: list[Target], dancers: int = MAX_DANCERS) -> None:
        self.targets = targets
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sock6: socket.socket | None = None  # opened for the first IPv6 target
        # One encoder per profile (and per dancer for vmc), with the targets it feeds.
        self.encoders: dict[tuple[str, int], PoseEncoder] = {}
        for t in targets:
            key = (t.profile, t.dancer)
            if key not in self.encoders:
                self.encoders[key] = PoseEncoder(t.profile, dancers=dancers, dancer=t.dancer)
        self._routes = [
            (enc, [t for t in targets if (t.profile, t.dancer) == key])
            for key, enc in self.encoders.items()
        ]
        self.sent = 0
        # Listeners that see every pose and event as sent (the rehearsal recorder): a
        # replay feeding the same values back re-encodes the same bytes.
        self.taps: list = []
        # The tick and audio threads both send; the lock keeps each send and its tap
        # together (recorded order = wire order). Held only around non-blocking sends.
        self._lock = threading.Lock()
        self._warn = ThrottledLog(log, interval=5.0)  # per target
        for t in targets:
            family = socket.AF_INET6 if ":" in t.host else socket.AF_INET
            try:
                info = socket.getaddrinfo(t.host, t.port, family, socket.SOCK_DGRAM)
                t.addr = info[0][4]
            except OSError as exc:
                log.warning(
                    "OSC target %s:%d cannot be resolved (%s); skipping it", t.host, t.port, exc
                )
                continue
            if family == socket.AF_INET6 and self.sock6 is None:
                try:
                    self.sock6 = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM)
                    self.sock6.setblocking(False)
                except OSError as exc:
                    log.warning("OSC target %s: no IPv6 here (%s); skipping it", t.host, exc)
                    t.addr = None

    def _send(self, t: Target, data: bytes | bytearray) -> None:
        if t.addr is None:
            return
        sock = self.sock6 if len(t.addr) == 4 else self.sock
        if sock is None:  # an IPv6 target where IPv6 could not open: already skipped
            return
        try:
            sock.sendto(data, t.addr)
            self.sent += 1
        except OSError as exc:  # unreachable, buffer full: report, never stop the show
            t.errors += 1
            self._warn(
                (t.host, t.port),
                "OSC target %s:%d: %s (%d errors so far)",
                t.host,
                t.port,
                exc,
                t.errors,
            )

    def check_crew(self, dancers: int) -> None:
        """Refuse (ConfigError) a vmc target whose dancer a crew of `dancers` lacks."""
        check_crew(self.targets, dancers)

    def send_pose(self, pose: Pose, tracking: bool = True) -> None:
        """One tick to every target in its profile's encoding (every dancer of a crew;
        vmc: the target's dancer), and to the taps first."""
        with self._lock:
            for tap in self.taps:
                tap.pose(pose)
            for enc, targets in self._routes:
                if enc.dancer > 1 and enc.dancer > len(pose.dancers):
                    self._missing(enc.dancer, len(pose.dancers), targets)
                    continue
                datagrams = enc.encode(pose, tracking)
                for t in targets:
                    for d in datagrams:
                        self._send(t, d)

    def _missing(self, dancer: int, n: int, targets: list[Target]) -> None:
        self._warn(
            ("dancer", dancer),
            "OSC target%s %s: dancer %d, but this tick has %d dancer%s; nothing is sent there",
            "s" if len(targets) > 1 else "",
            ", ".join(repr(t.spec) for t in targets),
            dancer,
            n,
            "s" if n > 1 else "",
        )

    def send_event(self, address: str, types: str, args: tuple) -> None:
        data = message(address, types, args)
        with self._lock:
            for tap in self.taps:
                tap.event(address, types, args)
            for t in self.targets:
                self._send(t, data)

    def close(self) -> None:
        self.sock.close()
        if self.sock6 is not None:
            self.sock6.close()


def check_crew(targets, dancers: int) -> None:
    """Refuse (ConfigError) a vmc target whose dancer a crew of `dancers` lacks."""
    for t in targets:
        if t.dancer > dancers:
            raise ConfigError(
                f"OSC target {t.spec!r}: dancer {t.dancer}, but the show has "
                f"{dancers} dancer{'s' if dancers > 1 else ''} ([crew] dancers)"
            )
