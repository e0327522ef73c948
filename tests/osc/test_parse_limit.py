"""The bounded decoder stops at a limit: the first N messages of a bundle and whether more
follow, the rest never decoded (a malformed tail past the limit is not even read), so a
sender's allowance bounds the work, not only what is applied."""

import struct

import pytest

from livedance.osc.parse import MAX_MESSAGES, OscParseError, parse_datagram, parse_messages


def _msg(i: int) -> bytes:
    return b"/a\0\0,i\0\0" + struct.pack(">i", i)


def _bundle(parts: list[bytes]) -> bytes:
    return (
        b"#bundle\0" + struct.pack(">Q", 1) + b"".join(struct.pack(">i", len(p)) + p for p in parts)
    )


def test_the_first_messages_and_whether_more_follow():
    b = _bundle([_msg(i) for i in range(10)])
    msgs, more = parse_messages(b, 3)
    assert [m.args for m in msgs] == [(0,), (1,), (2,)] and more
    msgs, more = parse_messages(b, 10)
    assert len(msgs) == 10 and not more
    assert parse_messages(b, 0) == ([], True)


def test_a_malformed_tail_past_the_limit_is_never_decoded():
    b = _bundle([_msg(0), _msg(1), b"/b\0\0,q\0\0"])  # an unsupported tag last
    msgs, more = parse_messages(b, 2)
    assert len(msgs) == 2 and more
    with pytest.raises(OscParseError, match="unsupported type tag"):
        parse_messages(b, 3)


def test_parse_datagram_still_refuses_more_than_the_cap():
    with pytest.raises(OscParseError, match=f"more than {MAX_MESSAGES}"):
        parse_datagram(_bundle([_msg(i) for i in range(MAX_MESSAGES + 1)]))
    assert len(parse_datagram(_bundle([_msg(i) for i in range(MAX_MESSAGES)]))) == MAX_MESSAGES
