"""OSC encoding for the pose stream: prebuilt bundle templates, filled in place per frame.

Every frame has the same addresses and type tags, so each bundle is built once as bytes
with the argument slots left open; a frame only scatters its numbers into those slots
through big-endian numpy views (no per-message building, no allocation). The bytes are
standard OSC 1.0 (python-osc and liblo parse them; tests check both).

Profiles (docs/osc.md):
- core: three bundles (torso+root, arms, legs), each opening with /livedance/frame ,iff,
  then /livedance/p1/<joint>/pos ,fff and /livedance/p1/<joint>/rot ,ffff (local
  quaternion x y z w); the torso bundle also carries /livedance/p1/root/trans ,fff.
- td: /livedance/p1/<joint>:tx|ty|tz|rx|ry|rz single floats (TouchDesigner OSC In CHOP),
  world position in metres and local rotation as Euler degrees, rotate order xyz
  (extrinsic x, then y, then z), at most 40 messages per bundle.
- packed: one bundle: /livedance/frame ,iff, /livedance/p1/pos 72f, /livedance/p1/rot 96f.
"""

from __future__ import annotations

import struct

import numpy as np

from livedance.motion.skeleton import SMPL_JOINT_NAMES

MAX_DATAGRAM = 1472
IMMEDIATE = b"\x00\x00\x00\x00\x00\x00\x00\x01"
PROFILES = ("core", "td", "packed")

TORSO = ("pelvis", "spine1", "spine2", "spine3", "neck", "head")
ARMS = ("left_collar", "right_collar", "left_shoulder", "right_shoulder", "left_elbow",
        "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand")
LEGS = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
        "left_foot", "right_foot")
TD_CHANNELS = ("tx", "ty", "tz", "rx", "ry", "rz")


def _pad(b: bytes) -> bytes:
    return b + b"\x00" * (4 - len(b) % 4)


def message(address: str, types: str, args: tuple = ()) -> bytes:
    """One OSC message (i, f and s arguments), the plain way (for events)."""
    out = _pad(address.encode()) + _pad(("," + types).encode())
    for t, a in zip(types, args, strict=True):
        if t == "i":
            out += struct.pack(">i", int(a))
        elif t == "f":
            out += struct.pack(">f", float(a))
        elif t == "s":
            out += _pad(str(a).encode())
        else:
            raise ValueError(f"unsupported OSC type {t!r}")
    return out


class BundleTemplate:
    """A bundle of messages with float/int argument slots filled in place."""

    def __init__(self, messages: list[tuple[str, str]]) -> None:
        parts = [b"#bundle\x00", IMMEDIATE]
        float_slots: list[int] = []
        int_slots: list[int] = []
        pos = 16
        for address, types in messages:
            head = _pad(address.encode()) + _pad(("," + types).encode())
            body = len(types) * 4
            parts.append(struct.pack(">i", len(head) + body))
            parts.append(head)
            parts.append(b"\x00" * body)
            pos += 4 + len(head)
            for k, t in enumerate(types):
                (float_slots if t == "f" else int_slots).append((pos + 4 * k) // 4)
            pos += body
        self.buf = bytearray(b"".join(parts))
        if len(self.buf) > MAX_DATAGRAM:
            raise ValueError(f"bundle of {len(self.buf)} bytes exceeds {MAX_DATAGRAM}")
        self._f = np.frombuffer(self.buf, dtype=">f4")
        self._i = np.frombuffer(self.buf, dtype=">i4")
        self.float_slots = np.array(float_slots, dtype=np.intp)
        self.int_slots = np.array(int_slots, dtype=np.intp)

    def fill(self, floats: np.ndarray, ints: np.ndarray | None = None) -> bytearray:
        self._f[self.float_slots] = floats
        if ints is not None:
            self._i[self.int_slots] = ints
        return self.buf


class PoseEncoder:
    """Encodes one pose frame for a profile; `encode` returns the datagrams (buffers
    reused by the next call)."""

    def __init__(self, profile: str = "core", performer: int = 1) -> None:
        if profile not in PROFILES:
            raise ValueError(f"OSC profile {profile!r}: expected one of {', '.join(PROFILES)}")
        self.profile = profile
        p = f"/livedance/p{performer}"
        idx = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
        frame = ("/livedance/frame", "iff")
        self._bundles: list[tuple[BundleTemplate, np.ndarray]] = []
        # Each bundle's floats are gathered from one flat per-frame vector by an index:
        # [seconds, phase, pos (72), quat (96), trans (3), euler (72)].
        self._flat = np.zeros(2 + 72 + 96 + 3 + 72, dtype=np.float32)
        o_pos, o_quat, o_trans, o_eul = 2, 74, 170, 173
        if profile == "core":
            for group in (TORSO, ARMS, LEGS):
                msgs, gather = [frame], [0, 1]
                if group is TORSO:
                    msgs.append((f"{p}/root/trans", "fff"))
                    gather += [o_trans, o_trans + 1, o_trans + 2]
                for name in group:
                    j = idx[name]
                    msgs += [(f"{p}/{name}/pos", "fff"), (f"{p}/{name}/rot", "ffff")]
                    gather += [o_pos + 3 * j + k for k in range(3)]
                    gather += [o_quat + 4 * j + k for k in range(4)]
                self._bundles.append((BundleTemplate(msgs), np.array(gather, np.intp)))
        elif profile == "td":
            names = list(SMPL_JOINT_NAMES)
            for start in range(0, 24, 4):  # 4 joints x 6 channels: 24 messages, < 1472 B
                msgs, gather = [], []
                for name in names[start:start + 4]:
                    j = idx[name]
                    for c, ch in enumerate(TD_CHANNELS):
                        msgs.append((f"{p}/{name}:{ch}", "f"))
                        gather.append(o_pos + 3 * j + c if c < 3 else o_eul + 3 * j + c - 3)
                self._bundles.append((BundleTemplate(msgs), np.array(gather, np.intp)))
        else:
            msgs = [frame, (f"{p}/pos", "f" * 72), (f"{p}/rot", "f" * 96)]
            gather = [0, 1] + list(range(o_pos, o_pos + 72)) + list(range(o_quat, o_quat + 96))
            self._bundles.append((BundleTemplate(msgs), np.array(gather, np.intp)))
        self._frame_int = np.zeros(1, dtype=np.int32)
        self.needs_euler = profile == "td"

    def encode(self, frame: int, seconds: float, phase: float, positions: np.ndarray,
               quats: np.ndarray, trans: np.ndarray,
               euler: np.ndarray | None = None) -> list[bytearray]:
        f = self._flat
        f[0], f[1] = seconds, phase
        f[2:74] = positions.reshape(-1)
        f[74:170] = quats.reshape(-1)
        f[170:173] = trans
        if euler is not None:
            f[173:245] = euler.reshape(-1)
        self._frame_int[0] = frame
        out = []
        for tmpl, gather in self._bundles:
            out.append(tmpl.fill(f[gather], self._frame_int if len(tmpl.int_slots) else None))
        return out
