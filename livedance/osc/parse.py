"""A bounded OSC datagram decoder for untrusted input (the show's control port).

python-osc's parser trusts element sizes and nesting (a bundle element of size -4 loops
forever, deep nesting recurses to the interpreter's limit) and its server parks a thread
per future timetag. This decoder is iterative, checks every length against what is left
of the datagram, caps nesting depth, message count and string length, and returns the
messages with their bundle timetag; it never sleeps. Anything malformed raises
`OscParseError` saying what is wrong.

Types read: i, f, s, S (string), d, h, T, F, N, I (impulse), b (blob, kept as bytes).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

MAX_DATAGRAM = 65507  # the largest UDP payload over IPv4
MAX_DEPTH = 8
MAX_MESSAGES = 256
MAX_STRING = 1024


class OscParseError(ValueError):
    pass


@dataclass
class OscMessage:
    address: str
    args: tuple
    timetag: int = 1  # 1 = "immediately" (OSC 1.0); bundles give their own


def _string(data: bytes, i: int, end: int) -> tuple[str, int]:
    j = data.find(b"\0", i, min(end, i + MAX_STRING + 1))
    if j < 0:
        raise OscParseError(f"unterminated or over-long string at byte {i}")
    try:
        s = data[i:j].decode("utf-8")
    except UnicodeDecodeError:
        raise OscParseError(f"string at byte {i} is not UTF-8") from None
    nxt = (j + 4) & ~3  # the terminator is padded to a multiple of 4
    if nxt > end:
        raise OscParseError(f"string padding at byte {j} runs past the end")
    return s, nxt


def _message(data: bytes, i: int, end: int, timetag: int) -> OscMessage:
    address, i = _string(data, i, end)
    if not address.startswith("/"):
        raise OscParseError(f"address {address[:40]!r} does not start with /")
    if i >= end:
        return OscMessage(address, (), timetag)  # no type tag string (old senders)
    tags, i = _string(data, i, end)
    if not tags.startswith(","):
        raise OscParseError(f"{address}: type tags {tags[:20]!r} do not start with ,")
    args: list = []
    for t in tags[1:]:
        if t in "if":
            if i + 4 > end:
                raise OscParseError(f"{address}: argument '{t}' runs past the end")
            args.append(struct.unpack_from(">i" if t == "i" else ">f", data, i)[0])
            i += 4
        elif t in "dh":
            if i + 8 > end:
                raise OscParseError(f"{address}: argument '{t}' runs past the end")
            args.append(struct.unpack_from(">d" if t == "d" else ">q", data, i)[0])
            i += 8
        elif t in "sS":
            s, i = _string(data, i, end)
            args.append(s)
        elif t == "b":
            if i + 4 > end:
                raise OscParseError(f"{address}: blob size runs past the end")
            (n,) = struct.unpack_from(">i", data, i)
            if n < 0 or i + 4 + n > end:
                raise OscParseError(f"{address}: blob of {n} bytes does not fit")
            args.append(bytes(data[i + 4 : i + 4 + n]))
            i += 4 + ((n + 3) & ~3)
        elif t in "TF":
            args.append(t == "T")
        elif t in "NI":
            args.append(None)
        else:
            raise OscParseError(f"{address}: unsupported type tag {t!r}")
    return OscMessage(address, tuple(args), timetag)


def parse_datagram(data: bytes) -> list[OscMessage]:
    """Every message in a datagram (bundles flattened, in order), or OscParseError."""
    out, more = parse_messages(data, MAX_MESSAGES)
    if more:
        raise OscParseError(f"more than {MAX_MESSAGES} messages in one datagram")
    return out


def parse_messages(data: bytes, limit: int = MAX_MESSAGES) -> tuple[list[OscMessage], bool]:
    """The first `limit` messages of a datagram (bundles flattened, in order) and whether
    more follow them; what follows is not decoded (a sender's allowance bounds the work,
    not only what is applied). A malformed datagram, or a part of it before the limit,
    raises OscParseError."""
    if len(data) > MAX_DATAGRAM:
        raise OscParseError(f"datagram of {len(data)} bytes is too large")
    if len(data) % 4:
        raise OscParseError(f"datagram of {len(data)} bytes is not a multiple of 4")
    out: list[OscMessage] = []
    # Work list of (start, end, depth, timetag): no recursion, however deep the nesting.
    todo = [(0, len(data), 0, 1)]
    while todo:
        start, end, depth, tag = todo.pop()
        if data.startswith(b"#bundle\0", start):
            if depth >= MAX_DEPTH:
                raise OscParseError(f"bundles nested deeper than {MAX_DEPTH}")
            if start + 16 > end:
                raise OscParseError("bundle header runs past the end")
            (tag,) = struct.unpack_from(">Q", data, start + 8)
            i = start + 16
            parts = []
            while i < end:
                if i + 4 > end:
                    raise OscParseError(f"bundle element size at byte {i} runs past the end")
                (n,) = struct.unpack_from(">i", data, i)
                if n <= 0 or n % 4 or i + 4 + n > end:
                    raise OscParseError(f"bundle element of size {n} at byte {i} is invalid")
                parts.append((i + 4, i + 4 + n, depth + 1, tag))
                i += 4 + n
            todo.extend(reversed(parts))  # keep the datagram's order
        else:
            if len(out) >= limit:
                return out, True
            out.append(_message(data, start, end, tag))
    return out, False
