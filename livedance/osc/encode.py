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
- vmc: the VMC protocol's Performer messages (VirtualMotionCapture, EVMC4U, VMC4B,
  VSeeFace, Warudo): /VMC/Ext/OK ,iiii (loaded, calibration state, calibration mode,
  tracking: 0 while the show holds or is frozen), /VMC/Ext/T ,f (seconds),
  /VMC/Ext/Root/Pos ,sfffffff ("root": the pelvis on the floor) and /VMC/Ext/Bone/Pos
  ,sfffffff per Unity HumanBodyBones bone (VMC_BONES), local position and local rotation,
  in Unity's left-handed frame: x mirrored, so an avatar facing +z keeps its left side
  on its left (position (-x, y, z), quaternion (x, -y, -z, w), as UniVRM converts).
  Two bundles a frame, each under 1472 bytes.
"""

from __future__ import annotations

import struct

import numpy as np

from livedance.engine.pose import Pose
from livedance.motion.rigs import VRM_BONES
from livedance.motion.skeleton import SMPL_JOINT_NAMES, SMPL_SKELETON

MAX_DATAGRAM = 1472
IMMEDIATE = b"\x00\x00\x00\x00\x00\x00\x00\x01"
PROFILES = ("core", "td", "packed", "vmc")

# SMPL joint -> Unity HumanBodyBones name (VMC). SMPL's hand joints (the fingers' base)
# have no single HumanBodyBones bone and are not sent. Both rest poses are T-poses with
# world-aligned joint frames (VRM's normalized bones), so local rotations carry over.
VMC_BONES = VRM_BONES  # SMPL joint -> HumanBodyBones (motion/rigs.py)
# Right-handed (x left of a dancer facing +z) to Unity's left-handed frame: mirror x.
VMC_POS_SIGN = np.array([-1.0, 1.0, 1.0], np.float32)
VMC_QUAT_SIGN = np.array([1.0, -1.0, -1.0, 1.0], np.float32)

TORSO = ("pelvis", "spine1", "spine2", "spine3", "neck", "head")
ARMS = (
    "left_collar",
    "right_collar",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
)
LEGS = (
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_foot",
    "right_foot",
)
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

    def __init__(self, messages: list[tuple]) -> None:
        """`messages`: (address, types) or (address, types, strings): an "s" argument is
        a constant (the next of `strings`), written once; i and f are slots."""
        parts = [b"#bundle\x00", IMMEDIATE]
        float_slots: list[int] = []
        int_slots: list[int] = []
        pos = 16
        for address, types, *rest in messages:
            strings = list(rest[0]) if rest else []
            head = _pad(address.encode()) + _pad(("," + types).encode())
            body = b""
            slots = []
            for t in types:
                if t == "s":
                    body += _pad(strings.pop(0).encode())
                else:
                    slots.append((t, len(body)))
                    body += b"\x00" * 4
            parts.append(struct.pack(">i", len(head) + len(body)))
            parts.append(head)
            parts.append(body)
            pos += 4 + len(head)
            for t, off in slots:
                (float_slots if t == "f" else int_slots).append((pos + off) // 4)
            pos += len(body)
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
                for name in names[start : start + 4]:
                    j = idx[name]
                    for c, ch in enumerate(TD_CHANNELS):
                        msgs.append((f"{p}/{name}:{ch}", "f"))
                        gather.append(o_pos + 3 * j + c if c < 3 else o_eul + 3 * j + c - 3)
                self._bundles.append((BundleTemplate(msgs), np.array(gather, np.intp)))
        elif profile == "packed":
            msgs = [frame, (f"{p}/pos", "f" * 72), (f"{p}/rot", "f" * 96)]
            gather = [0, 1] + list(range(o_pos, o_pos + 72)) + list(range(o_quat, o_quat + 96))
            self._bundles.append((BundleTemplate(msgs), np.array(gather, np.intp)))
        else:
            self._vmc_setup(idx)
        self._frame_int = np.zeros(1, dtype=np.int32)
        self.needs_euler = profile == "td"

    def _vmc_setup(self, idx: dict[str, int]) -> None:
        """VMC: flat = [seconds, root pos (3), root quat (4), then per bone local pos (3)
        and quat (4)]; bundle 0 opens with OK and T and the root."""

        names = list(VMC_BONES)
        self._vmc_joints = np.array([idx[n] for n in names], np.intp)
        offsets = SMPL_SKELETON.offsets[self._vmc_joints].astype(np.float32) * VMC_POS_SIGN
        self._vmc = np.zeros(8 + 7 * len(names), np.float32)
        self._vmc_bone = self._vmc[8:].reshape(len(names), 7)
        self._vmc_bone[:, :3] = offsets  # bone positions: the rest offsets (Hips: per frame)
        self._vmc[7] = 1.0  # root rotation: identity (the hips carry the turn)
        self._vmc_ok = np.array([1, 3, 0, 1], np.int32)
        bone = "/VMC/Ext/Bone/Pos"
        half = (len(names) + 1) // 2
        for b, chunk in enumerate((names[:half], names[half:])):
            msgs, gather = [], []
            if b == 0:
                msgs += [
                    ("/VMC/Ext/OK", "iiii"),
                    ("/VMC/Ext/T", "f"),
                    ("/VMC/Ext/Root/Pos", "sfffffff", ("root",)),
                ]
                gather += list(range(0, 8))
            for n in chunk:
                k = names.index(n)
                msgs.append((bone, "sfffffff", (VMC_BONES[n],)))
                gather += [8 + 7 * k + c for c in range(7)]
            self._bundles.append((BundleTemplate(msgs), np.array(gather, np.intp)))

    def encode(self, pose: Pose, tracking: bool = True) -> list[bytearray]:
        """The datagrams of one pose in this profile (its Euler angles where the profile
        sends them and the pose has them)."""
        if self.profile == "vmc":
            return self._encode_vmc(pose.seconds, pose.positions, pose.quats, tracking)
        f = self._flat
        f[0], f[1] = pose.seconds, pose.phase
        f[2:74] = pose.positions.reshape(-1)
        f[74:170] = pose.quats.reshape(-1)
        f[170:173] = pose.trans
        if pose.euler is not None and self.needs_euler:
            f[173:245] = pose.euler.reshape(-1)
        self._frame_int[0] = pose.frame
        out = []
        for tmpl, gather in self._bundles:
            out.append(tmpl.fill(f[gather], self._frame_int if len(tmpl.int_slots) else None))
        return out

    def _encode_vmc(
        self, seconds: float, positions: np.ndarray, quats: np.ndarray, tracking: bool
    ) -> list[bytearray]:
        v = self._vmc
        v[0] = seconds
        pelvis = positions[0]
        v[1], v[2], v[3] = -pelvis[0], 0.0, pelvis[2]  # root: the pelvis on the floor
        self._vmc_bone[:, 3:] = quats[self._vmc_joints] * VMC_QUAT_SIGN
        self._vmc_bone[0, :3] = (0.0, pelvis[1], 0.0)  # hips above the root
        self._vmc_ok[3] = 1 if tracking else 0
        out = []
        for n, (tmpl, gather) in enumerate(self._bundles):
            out.append(tmpl.fill(v[gather], self._vmc_ok if n == 0 else None))
        return out
