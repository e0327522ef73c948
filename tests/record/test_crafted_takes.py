"""Crafted takes (real files written record by record) never make replay or export-motion
print a traceback: a record that cannot be sent is damage, named by its byte offset, and
the take replays up to it; a zero quaternion never becomes NaN in an export."""

import json
import socket

import numpy as np
import pytest
from helpers import run_cli

from livedance.motion.npzfile import load_npz
from livedance.record.session import open_session
from livedance.record.stream import EVENT, MAGIC, _frame, json_record, pose_record

FPS = 60
IDENTITY = np.tile(np.array([0, 0, 0, 1], np.float32), (24, 1))


def _pose(f: int, quats=IDENTITY, **head) -> bytes:
    h = {"frame": f, "seconds": f / FPS, "wall": f / FPS, "phase": 0.0} | head
    pos = np.zeros((24, 3), np.float32) + f * 0.01
    return pose_record(
        h["frame"], h["seconds"], h["wall"], h["phase"], pos, quats, np.zeros(3), np.zeros((24, 3))
    )


def _beat(types: str, values: list) -> bytes:
    return json_record(EVENT, {"t": 0.0, "a": "/livedance/beat", "ty": types, "v": values})


def _take(tmp_path, records: list[bytes], meta: bytes | None = None):
    take = tmp_path / "take-001"
    take.mkdir()
    (take / "stream.ldr").write_bytes(MAGIC + b"".join(records))
    if meta is None:
        meta = json.dumps({"format": 1, "fps": FPS, "complete": True}).encode()
    (take / "session.json").write_bytes(meta)
    return take


def _replay_and_export(take, tmp_path):
    """`replay` (to a socket of ours) and `export-motion` to npz: both exit 0, no traceback;
    returns (replay's stderr, the exported motion)."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    try:
        port = sink.getsockname()[1]
        proc = run_cli("replay", take, "--no-window", "-q", "--osc", f"127.0.0.1:{port}",
                       check=False, timeout=60)  # fmt: skip
    finally:
        sink.close()
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-1500:]
    out = tmp_path / "out.npz"
    exp = run_cli("export-motion", take, "--out", out, check=False, timeout=60)
    assert exp.returncode == 0 and "Traceback" not in exp.stderr, exp.stderr[-1500:]
    return proc.stderr + exp.stderr, load_npz(out)


GOOD = [_pose(f) for f in range(6)]


@pytest.mark.parametrize(
    ("bad", "why"),
    [
        (_pose(6, wall=1e12), "pose wall time 1e+12 s is out of range"),
        (_pose(6, wall=float("inf")), "are not finite"),
        (_pose(6, seconds=float("nan")), "are not finite"),
        (_pose(6, frame=1 << 40), "pose frame 1099511627776 is out of range"),
    ],
    ids=["wall-1e12", "wall-inf", "seconds-nan", "frame-2^40"],
)
def test_a_pose_that_cannot_be_sent_is_damage_named_and_the_take_replays_before_it(
    tmp_path, bad, why
):
    take = _take(tmp_path, [*GOOD, bad, _pose(7)])
    s = open_session(take)
    assert len(s.poses) == 6 and s.damage is not None and why in s.damage.reason
    offset = len(MAGIC) + sum(map(len, GOOD))
    assert f"at byte {offset} (after 6 records" in s.describe_damage()
    err, motion = _replay_and_export(take, tmp_path)
    assert why in err and len(motion) == 6


def test_a_record_nested_too_deeply_is_damage(tmp_path):
    deep = _frame(EVENT, b"[" * 100_000 + b"]" * 100_000)
    take = _take(tmp_path, [*GOOD, deep, _pose(6)])
    s = open_session(take)
    assert len(s.poses) == 6 and "nested too deeply" in s.damage.reason
    err, motion = _replay_and_export(take, tmp_path)
    assert "nested too deeply" in err and len(motion) == 6


@pytest.mark.parametrize(
    ("types", "values"),
    [
        ("ifs", [1, 120.0, "x"]),  # a string where the beat-in-bar belongs
        ("ssi", ["a", "b", 2]),  # a string where the tempo belongs
        ("i", [1]),  # no tempo at all
        ("", []),
    ],
)
def test_odd_but_well_typed_beat_events_are_sent_as_recorded(tmp_path, types, values):
    take = _take(tmp_path, [GOOD[0], _beat(types, values), *GOOD[1:]])
    assert open_session(take).events[0] == [("/livedance/beat", types, tuple(values))]
    _, motion = _replay_and_export(take, tmp_path)
    assert len(motion) == 6


@pytest.mark.parametrize(
    ("types", "values"),
    [
        ("iff", [1 << 40, 120.0, 0.5]),  # not an int32
        ("if", [1, 1e39]),  # not a float32
        ("is", [1, "\ud800"]),  # not UTF-8
        ("if", [1, True]),
    ],
)
def test_events_osc_cannot_carry_are_skipped_and_counted(tmp_path, types, values):
    take = _take(tmp_path, [GOOD[0], _beat(types, values), *GOOD[1:]])
    s = open_session(take)
    assert s.events[0] == [] and s.skipped == {"malformed events": 1}
    _, motion = _replay_and_export(take, tmp_path)
    assert len(motion) == 6


@pytest.mark.parametrize(
    "meta",
    [b"\xff\xfe{\x00", b"[" * 100_000 + b"]" * 100_000, b'{"fps": 1e400}'],
    ids=["not-utf8", "nested", "huge"],
)
def test_a_crafted_session_json_is_named_and_the_take_still_replays(tmp_path, meta):
    take = _take(tmp_path, GOOD, meta=meta)
    s = open_session(take)
    assert s.fps == 60.0 and len(s.poses) == 6
    err, motion = _replay_and_export(take, tmp_path)
    assert "session.json" in err and len(motion) == 6


def test_a_zero_quaternion_holds_the_last_good_rotation_never_nan(tmp_path):
    turned = IDENTITY.copy()
    turned[5] = [0, np.sin(0.3), 0, np.cos(0.3)]
    zero = turned.copy()
    zero[5] = 0.0
    zero[0] = 0.0
    records = [_pose(0, zero), _pose(1, turned), _pose(2, zero), _pose(3, turned)]
    take = _take(tmp_path, records)
    s = open_session(take)
    assert s.repaired == [0, 2]
    assert np.array_equal(s.poses[0].quats[0], [0, 0, 0, 1])  # nothing good before: identity
    assert np.array_equal(s.poses[2].quats, turned)  # the last good pose's rotations
    err, motion = _replay_and_export(take, tmp_path)
    assert "the first at frame 0" in err and "zero quaternion" in err
    assert np.isfinite(motion.rotations).all() and len(motion) == 4
    assert np.allclose(motion.rotations[2], motion.rotations[1])
    bvh = tmp_path / "out.bvh"
    exp = run_cli("export-motion", take, "--out", bvh, check=False, timeout=60)
    assert exp.returncode == 0 and "nan" not in bvh.read_text().lower()
