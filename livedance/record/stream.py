"""The session stream file (`stream.ldr`): append-only, length-prefixed, CRC-checked
records, so a file cut short by a crash (or damaged) reads back up to the last good
record and says where the damage starts.

File: MAGIC, then records `<I len><I crc32><B kind>` + payload (len bytes; the CRC covers
kind and payload). Kinds:
- POSE: `<qddf` frame, seconds (audio clock), wall (monotonic seconds since the take
  started: when the tick sent it), beat phase, then 243 float32: positions (24x3,
  metres), local quaternions (24x4, x y z w), root translation (3), Euler xyz degrees
  (24x3): exactly the values the OSC encoder was given, so replay re-encodes the same bytes.
- EVENT: JSON {"t", "a", "ty", "v"}: an OSC event as sent (beat, onset, rms, status).
- CONTROL: JSON {"t", "kind", "name", "value"}: a control change or action (OSC, MIDI, keys).
- FEATURES: `<q` frame + 35 float32: the music features of one hop.
- CREW (a crew's tick, in place of POSE; format 2 takes): `<qddf` as POSE, `<I` the
  number of dancers N (2..MAX_DANCERS), then N x 243 float32, each dancer's as in POSE,
  dancer 1 first. One record a tick, so a cut never splits a tick's crew. A reader that
  predates crews skips the kind (session.json's format 2 has it refuse the take first).
"""

from __future__ import annotations

import json
import math
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from livedance.config import MAX_DANCERS

MAGIC = b"LDSTREAM1\n"
HEAD = struct.Struct("<IIB")
POSE, EVENT, CONTROL, FEATURES, CREW = 1, 2, 3, 4, 5
POSE_HEAD = struct.Struct("<qddf")
CREW_COUNT = struct.Struct("<I")
POSE_FLOATS = 72 + 96 + 3 + 72
MAX_RECORD = 1 << 20
# A pose's frame goes out as an OSC int32; its wall time (seconds since the take started)
# paces replay: a take is shorter than this.
FRAME_RANGE = (-(1 << 31), (1 << 31) - 1)
MAX_WALL_S = 1e6


def pose_record(
    frame: int,
    seconds: float,
    wall: float,
    phase: float,
    positions: np.ndarray,
    quats: np.ndarray,
    trans: np.ndarray,
    euler: np.ndarray,
) -> bytes:
    floats = np.concatenate(
        [
            np.asarray(positions, np.float32).ravel(),
            np.asarray(quats, np.float32).ravel(),
            np.asarray(trans, np.float32).ravel(),
            np.asarray(euler, np.float32).ravel(),
        ]
    )
    return _frame(
        POSE,
        POSE_HEAD.pack(int(frame), float(seconds), float(wall), float(phase)) + floats.tobytes(),
    )


def crew_record(
    frame: int,
    seconds: float,
    wall: float,
    phase: float,
    dancers: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
) -> bytes:
    """A crew's tick: every dancer's (positions, quats, trans, euler), dancer 1 first."""
    floats = np.concatenate([np.asarray(a, np.float32).ravel() for d in dancers for a in d])
    return _frame(
        CREW,
        POSE_HEAD.pack(int(frame), float(seconds), float(wall), float(phase))
        + CREW_COUNT.pack(len(dancers))
        + floats.tobytes(),
    )


def json_record(kind: int, obj: dict) -> bytes:
    return _frame(kind, json.dumps(obj, separators=(",", ":")).encode())


def features_record(frame: int, feats: np.ndarray) -> bytes:
    return _frame(FEATURES, struct.pack("<q", int(frame)) + np.asarray(feats, np.float32).tobytes())


def _frame(kind: int, payload: bytes) -> bytes:
    body = bytes([kind]) + payload
    return HEAD.pack(len(payload), zlib.crc32(body), kind) + payload


@dataclass
class PoseRec:
    frame: int
    seconds: float
    wall: float
    phase: float
    positions: np.ndarray  # (24, 3) float32
    quats: np.ndarray  # (24, 4)
    trans: np.ndarray  # (3,)
    euler: np.ndarray  # (24, 3)
    # A crew's tick (on dancer 1's record): every dancer's record, this one first; empty
    # for a solo take and on the others, which share this one's frame, times and phase.
    crew: tuple[PoseRec, ...] = ()

    @property
    def dancers(self) -> tuple[PoseRec, ...]:
        return self.crew or (self,)


@dataclass
class Damage:
    offset: int  # byte offset of the first bad record
    records: int  # good records before it
    seconds: float  # audio-clock time of the last good pose
    reason: str


class StreamReader:
    """Iterates (kind, record) pairs; `damage` is set when the file ends inside a record
    or a record fails its check."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.damage: Damage | None = None

    def __iter__(self) -> Iterator[tuple[int, Any]]:
        data = self.path.read_bytes()
        if not data.startswith(MAGIC):
            self.damage = Damage(0, 0, 0.0, "not a livedance stream (bad header)")
            return
        pos, n, last_t = len(MAGIC), 0, 0.0
        while pos < len(data):
            why = None
            if pos + HEAD.size > len(data):
                why = "ends inside a record header (cut short)"
            else:
                length, crc, kind = HEAD.unpack_from(data, pos)
                end = pos + HEAD.size + length
                if length > MAX_RECORD:
                    why = f"record length {length} is implausible"
                elif end > len(data):
                    why = "ends inside a record (cut short)"
                elif zlib.crc32(data[pos + HEAD.size - 1 : end]) != crc:
                    why = "record checksum mismatch"
            if why is not None:
                self.damage = Damage(pos, n, last_t, why)
                return
            payload = data[pos + HEAD.size : end]
            try:
                rec = _decode(kind, payload)
            except RecursionError:
                self.damage = Damage(pos, n, last_t, f"record of kind {kind} is nested too deeply")
                return
            except (ValueError, struct.error, json.JSONDecodeError) as exc:
                self.damage = Damage(pos, n, last_t, f"bad record of kind {kind}: {exc}")
                return
            if kind in (POSE, CREW):
                last_t = rec.seconds
            n += 1
            pos = end
            if rec is not None:
                yield kind, rec


def _pose_rec(frame: int, seconds: float, wall: float, phase: float, f: np.ndarray) -> PoseRec:
    return PoseRec(
        frame,
        seconds,
        wall,
        phase,
        f[:72].reshape(24, 3),
        f[72:168].reshape(24, 4),
        f[168:171],
        f[171:].reshape(24, 3),
    )


def _decode(kind: int, payload: bytes):
    if kind in (POSE, CREW):
        frame, seconds, wall, phase = POSE_HEAD.unpack_from(payload)
        n, offset = 1, POSE_HEAD.size
        if kind == CREW:
            (n,) = CREW_COUNT.unpack_from(payload, offset)
            offset += CREW_COUNT.size
            if not 2 <= n <= MAX_DANCERS:
                raise ValueError(f"crew record of {n} dancers (a crew has 2 to {MAX_DANCERS})")
        f = np.frombuffer(payload, np.float32, offset=offset)
        if f.size != n * POSE_FLOATS:
            raise ValueError(
                f"{'crew' if kind == CREW else 'pose'} record holds {f.size} floats, "
                f"expected {n * POSE_FLOATS}"
            )
        if not FRAME_RANGE[0] <= frame <= FRAME_RANGE[1]:
            raise ValueError(f"pose frame {frame} is out of range (an OSC int32)")
        if not all(math.isfinite(x) for x in (seconds, wall, phase)):
            raise ValueError(f"pose times {seconds:g} / {wall:g} / {phase:g} are not finite")
        if not 0.0 <= wall <= MAX_WALL_S:
            raise ValueError(f"pose wall time {wall:g} s is out of range (0 to {MAX_WALL_S:g})")
        if kind == POSE:
            return _pose_rec(frame, seconds, wall, phase, f)
        recs = [
            _pose_rec(frame, seconds, wall, phase, f[k * POSE_FLOATS : (k + 1) * POSE_FLOATS])
            for k in range(n)
        ]
        recs[0].crew = tuple(recs)
        return recs[0]
    if kind in (EVENT, CONTROL):
        return json.loads(payload)
    if kind == FEATURES:
        (frame,) = struct.unpack_from("<q", payload)
        return frame, np.frombuffer(payload, np.float32, offset=8)
    return None  # a newer kind: skipped, not damage
