"""Opening a recorded take: find it (a take folder, or the newest take in a folder of
takes), read its metadata and stream up to any damage, and turn it into motion.

Formats: 1 (a solo take, and every take before crews), 2 (a crew's: session.json
"dancers", one CREW record a tick holding every dancer). Each pose of `Session.poses` is
one tick, dancer 1's, with the crew's records in `crew` (record/stream.py)."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.motion.motion import SmplMotion
from livedance.motion.rotations import quaternion_to_matrix
from livedance.record.stream import (
    CONTROL,
    CREW,
    EVENT,
    FEATURES,
    POSE,
    Damage,
    PoseRec,
    StreamReader,
)

log = logging.getLogger(__name__)
# A quaternion shorter than this is no rotation (a zero written by a broken pose): it would
# normalise to NaN.
MIN_QUAT_NORM = 1e-6
READS_FORMAT = 2  # the newest take format this livedance reads


@dataclass
class Session:
    path: Path
    meta: dict
    poses: list[PoseRec] = field(default_factory=list)
    events: list[list[tuple[str, str, tuple]]] = field(default_factory=list)  # after pose i
    pre_events: list[tuple[str, str, tuple]] = field(default_factory=list)
    controls: list[dict] = field(default_factory=list)
    features: list[tuple[int, np.ndarray]] = field(default_factory=list)
    damage: Damage | None = None
    skipped: dict[str, int] = field(default_factory=dict)  # records left out, by kind
    repaired: list[int] = field(default_factory=list)  # frames whose zero quaternions were held

    @property
    def fps(self) -> float:
        return float(self.meta["fps"])

    @property
    def duration(self) -> float:
        return self.poses[-1].wall - self.poses[0].wall if self.poses else 0.0

    @property
    def dancers(self) -> int:
        """The dancers the take holds (the largest crew of any tick; 1 for a solo take)."""
        return max((len(p.dancers) for p in self.poses), default=1)

    def dancer(self, k: int) -> list[PoseRec]:
        """Dancer k's poses (1-based), one per tick that has the dancer; an InputError
        naming the take and its dancers for a k it does not hold."""
        n = self.dancers
        if not 1 <= k <= n:
            raise InputError(
                f"{self.path}: no dancer {k}: the take holds {n} dancer{'s' if n > 1 else ''}"
                + (f" (1 to {n})" if n > 1 else " (a solo take: dancer 1)")
            )
        out = [p.dancers[k - 1] for p in self.poses if len(p.dancers) >= k]
        if len(out) < len(self.poses):
            log.warning(
                "%s: dancer %d is on stage in %d of the take's %d ticks; using those",
                self.path,
                k,
                len(out),
                len(self.poses),
            )
        return out

    def describe_damage(self) -> str | None:
        d = self.damage
        if d is None:
            return None
        return (
            f"{self.path / 'stream.ldr'}: {d.reason} at byte {d.offset} (after {d.records} "
            f"records, {d.seconds:.2f} s of audio clock); using what comes before"
        )

    def motion(self, dancer: int = 1):  # SmplMotion
        """The dance as shown: one frame per output tick, local rotations and root (of
        dancer `dancer` in a crew's take: its place on the stage included)."""

        if not self.poses:
            raise InputError(f"{self.path}: the take holds no poses")
        poses = self.dancer(dancer)
        quats = np.stack([p.quats for p in poses]).astype(np.float64)
        quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
        trans = np.stack([p.trans for p in poses]).astype(np.float64)
        return SmplMotion(quaternion_to_matrix(quats), trans, self.fps)

    def positions(self, dancer: int = 1) -> np.ndarray:
        return np.stack([p.positions for p in self.dancer(dancer)])


def resolve_take(path: str | Path) -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such session folder")
    if (p / "stream.ldr").is_file():
        return p
    takes = sorted(t for t in p.glob("take-*") if (t / "stream.ldr").is_file())
    if not takes:
        raise InputError(f"{p}: not a recorded take (no stream.ldr) and holds no take-NNN folders")
    log.info("%s: using the newest take, %s", p, takes[-1].name)
    return takes[-1]


def _event(rec) -> tuple | None:
    """(address, types, args) of a recorded event, or None if it is not one (a wrong
    type or a missing field: the take is damaged there, the rest still replays)."""
    if not isinstance(rec, dict):
        return None
    a, ty, v = rec.get("a"), rec.get("ty"), rec.get("v")
    if not (
        isinstance(a, str)
        and isinstance(ty, str)
        and isinstance(v, list)
        and len(ty) == len(v)
        and set(ty) <= set("ifs")
    ):
        return None
    if not (a.startswith("/") and _utf8(a)):
        return None
    for t, x in zip(ty, v, strict=True):
        if t == "s":
            ok = isinstance(x, str) and _utf8(x)
        elif t == "i":  # an OSC int32
            ok = _number(x) and INT32[0] <= x <= INT32[1]
        else:  # an OSC float32
            ok = _number(x) and abs(x) <= FLOAT32_MAX
        if not ok:
            return None
    return a, ty, tuple(v)


INT32 = (-(1 << 31), (1 << 31) - 1)
FLOAT32_MAX = float(np.finfo(np.float32).max)


def _utf8(text: str) -> bool:
    """Whether `text` encodes as UTF-8 (JSON allows lone surrogates, OSC does not)."""
    try:
        text.encode()
    except UnicodeEncodeError:
        return False
    return True


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and bool(np.isfinite(x))


def _check_meta(meta, mp: Path) -> dict:
    """session.json as read: a newer format is refused; a wrong-typed field is named,
    ignored, and its default used, so the poses still replay."""
    if not isinstance(meta, dict):
        log.warning("%s: not a JSON object; ignoring it (assuming 60 fps)", mp)
        return {"fps": 60.0}
    fmt = meta.get("format", 1)
    if not isinstance(fmt, int) or isinstance(fmt, bool):
        raise InputError(f"{mp}: format {fmt!r} is not a format number")
    if fmt > READS_FORMAT:
        raise InputError(
            f"{mp}: format {fmt} is newer than this livedance reads ({READS_FORMAT}); "
            "upgrade livedance"
        )
    out = dict(meta)
    fps = meta.get("fps", 60.0)
    if not (_number(fps) and 1 <= fps <= 1000):
        if "fps" in meta:
            log.warning("%s: fps %r is not a frame rate; assuming 60", mp, fps)
        fps = 60.0
    out["fps"] = float(fps)
    if not isinstance(meta.get("complete", False), bool):
        log.warning(
            "%s: complete %r is not true/false; treating the take as unclosed", mp, meta["complete"]
        )
        out["complete"] = False
    return out


def _control_ok(rec) -> bool:
    """A control record as the recorder writes it: time, kind and name (value: any JSON)."""
    return (
        isinstance(rec, dict)
        and _number(rec.get("t"))
        and isinstance(rec.get("kind"), str)
        and isinstance(rec.get("name"), str)
    )


def open_session(path: str | Path) -> Session:
    take = resolve_take(path)
    meta: dict = {}
    mp = take / "session.json"
    try:
        meta = json.loads(mp.read_text())
    except FileNotFoundError:
        log.warning("%s: missing; assuming 60 fps", mp)
    except UnicodeDecodeError as exc:
        log.warning("%s: not UTF-8 text (byte %d); assuming 60 fps", mp, exc.start)
    except (OSError, json.JSONDecodeError) as exc:
        log.warning("%s: unreadable (%s); assuming 60 fps", mp, exc)
    except RecursionError:
        log.warning("%s: nested too deeply; assuming 60 fps", mp)
    meta = _check_meta(meta, mp)
    s = Session(take, meta)
    reader = StreamReader(take / "stream.ldr")
    skipped = {"non-finite poses": 0, "malformed events": 0, "malformed control records": 0}
    held: list[int] = []  # frames whose zero quaternions took the last good pose's rotations
    identity = np.tile(np.array([0, 0, 0, 1], np.float32), (24, 1))
    good_quats: list[np.ndarray] = []  # each dancer's last good rotations
    for kind, rec in reader:
        if kind in (POSE, CREW):
            if not all(
                np.isfinite(a).all() for d in rec.dancers for a in (d.positions, d.quats, d.trans)
            ):
                skipped["non-finite poses"] += 1  # never sent on, never written to a BVH
                continue
            repaired = False
            for k, d in enumerate(rec.dancers):
                if k == len(good_quats):
                    good_quats.append(identity)
                zero = np.linalg.norm(d.quats.astype(np.float64), axis=-1) < MIN_QUAT_NORM
                if zero.any():  # no rotation: hold the last good one (identity before any)
                    d.quats = np.where(zero[:, None], good_quats[k], d.quats)
                    repaired = True
                good_quats[k] = d.quats
            if repaired:
                held.append(rec.frame)
            s.poses.append(rec)
            s.events.append([])
        elif kind == EVENT:
            ev = _event(rec)
            if ev is None:
                skipped["malformed events"] += 1
                continue
            (s.events[-1] if s.events else s.pre_events).append(ev)
        elif kind == CONTROL:
            if _control_ok(rec):
                s.controls.append(rec)
            else:
                skipped["malformed control records"] += 1
        elif kind == FEATURES:
            s.features.append(rec)
    for what, n in skipped.items():
        if n:
            log.warning("%s: skipped %d %s", take, n, what)
    if held:
        log.warning(
            "%s: %d poses (the first at frame %d) hold a zero quaternion; they keep the "
            "last good pose's rotation there",
            take,
            len(held),
            held[0],
        )
    s.repaired = held
    s.skipped = {k: v for k, v in skipped.items() if v}
    s.damage = reader.damage
    if s.damage is not None:
        log.warning("%s", s.describe_damage())
    if not meta.get("complete", False) and s.damage is None:
        log.warning(
            "%s: the take was not closed cleanly (crash or kill); it reads to its end", take
        )
    return s
