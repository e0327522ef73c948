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

A crew (Pose.crew: every dancer's pose at the tick): core, td and packed send each dancer
K's bundles as dancer 1's with /livedance/pK in place of /livedance/p1, dancer 1 first,
every bundle as its own datagram (the same "immediately" time tag); the bundles that open
with /livedance/frame carry the tick's frame, seconds and phase (dancer 1's) for every
dancer. A VMC receiver takes one avatar: a vmc encoder sends one dancer (`dancer`), and
nothing at a tick whose crew has no such dancer.

All dancers' bundles live in one buffer and are filled by one gather and one scatter per
tick (the datagrams are memoryviews of it), so a crew of 8 costs little more than one.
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


# The flat per-dancer vector the bundles gather from:
# [seconds, phase, pos (72), quat (96), trans (3), euler (72)].
FLAT = 2 + 72 + 96 + 3 + 72
O_POS, O_QUAT, O_TRANS, O_EUL = 2, 74, 170, 173


def _dancer_bundles(profile: str, k: int) -> list[tuple[list[tuple], list[int]]]:
    """Dancer k's bundles in `profile` (core, td, packed): (messages, gather into its
    flat vector) each, under /livedance/pK."""
    p = f"/livedance/p{k}"
    idx = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
    frame = ("/livedance/frame", "iff")
    out: list[tuple[list[tuple], list[int]]] = []
    if profile == "core":
        for group in (TORSO, ARMS, LEGS):
            msgs, gather = [frame], [0, 1]
            if group is TORSO:
                msgs.append((f"{p}/root/trans", "fff"))
                gather += [O_TRANS, O_TRANS + 1, O_TRANS + 2]
            for name in group:
                j = idx[name]
                msgs += [(f"{p}/{name}/pos", "fff"), (f"{p}/{name}/rot", "ffff")]
                gather += [O_POS + 3 * j + c for c in range(3)]
                gather += [O_QUAT + 4 * j + c for c in range(4)]
            out.append((msgs, gather))
    elif profile == "td":
        names = list(SMPL_JOINT_NAMES)
        for start in range(0, 24, 4):  # 4 joints x 6 channels: 24 messages, < 1472 B
            msgs, gather = [], []
            for name in names[start : start + 4]:
                j = idx[name]
                for c, ch in enumerate(TD_CHANNELS):
                    msgs.append((f"{p}/{name}:{ch}", "f"))
                    gather.append(O_POS + 3 * j + c if c < 3 else O_EUL + 3 * j + c - 3)
            out.append((msgs, gather))
    else:  # packed
        msgs = [frame, (f"{p}/pos", "f" * 72), (f"{p}/rot", "f" * 96)]
        gather = [0, 1] + list(range(O_POS, O_POS + 72)) + list(range(O_QUAT, O_QUAT + 96))
        out.append((msgs, gather))
    return out


class PoseEncoder:
    """Encodes one pose frame for a profile; `encode` returns the datagrams (buffers
    reused by the next call). core, td and packed send every dancer of the pose's crew
    (prepared for `dancers`, grown once if a crew brings more); vmc sends dancer
    `dancer` (1-based) only."""

    def __init__(self, profile: str = "core", dancers: int = 1, dancer: int = 1) -> None:
        if profile not in PROFILES:
            raise ValueError(f"OSC profile {profile!r}: expected one of {', '.join(PROFILES)}")
        if dancer < 1 or (dancer > 1 and profile != "vmc"):
            raise ValueError(f"OSC profile {profile!r}: dancer {dancer} (vmc only, 1 or more)")
        self.profile = profile
        self.dancer = dancer
        self.needs_euler = profile == "td"
        self.capacity = 0
        self._bundles: list[tuple[BundleTemplate, np.ndarray]] = []  # vmc
        self._none: list[bytearray] = []
        if profile == "vmc":
            self._vmc_setup({n: i for i, n in enumerate(SMPL_JOINT_NAMES)})
        else:
            self._prepare(max(1, dancers))

    def _prepare(self, capacity: int) -> None:
        """Build the bundles of dancers 1..capacity into one buffer: their float slots,
        the flat-vector index each one takes (dancer k's flat is row k-1), and, for each
        crew size n, how many slots and which datagrams its n dancers fill."""
        parts: list[bytes] = []
        fslots: list[np.ndarray] = []
        gathers: list[np.ndarray] = []
        islots: list[np.ndarray] = []
        spans: list[tuple[int, int]] = []
        fcut, icut, dcut = [0], [0], [0]
        pos = 0
        for k in range(1, capacity + 1):
            for msgs, gather in _dancer_bundles(self.profile, k):
                t = BundleTemplate(msgs)
                parts.append(bytes(t.buf))
                fslots.append(t.float_slots + pos // 4)
                islots.append(t.int_slots + pos // 4)
                gathers.append(np.asarray(gather, np.intp) + (k - 1) * FLAT)
                spans.append((pos, pos + len(t.buf)))
                pos += len(t.buf)
            fcut.append(sum(len(a) for a in fslots))
            icut.append(sum(len(a) for a in islots))
            dcut.append(len(spans))
        self._buf = bytearray(b"".join(parts))
        self._f = np.frombuffer(self._buf, dtype=">f4")
        self._i = np.frombuffer(self._buf, dtype=">i4")
        self._fslots = np.concatenate(fslots)
        self._islots = np.concatenate(islots)
        self._gather = np.concatenate(gathers)
        # Big-endian throughout, as the slots are: gather and scatter copy, never convert
        # (a converting fancy-index copy allocates a buffer on every call).
        self._scratch = np.zeros(len(self._gather), ">f4")
        self._flats = np.zeros((capacity, FLAT), ">f4")
        self._flat_all = self._flats.reshape(-1)
        view = memoryview(self._buf)
        grams = [view[a:b] for a, b in spans]
        # Per crew size n (1..capacity): the slot count, the int slot count and the
        # datagrams of dancers 1..n (views sliced once, here, not per tick).
        self._fcut, self._icut = fcut, icut
        self._grams = [grams[: dcut[n]] for n in range(capacity + 1)]
        self.capacity = capacity

    def encode(self, pose: Pose, tracking: bool = True) -> list:
        """The datagrams of one tick in this profile: every dancer of the pose's crew
        (vmc: its dancer, or none if the crew has no such dancer), with Euler angles
        where the profile sends them and the poses have them."""
        dancers = pose.dancers
        if self.profile == "vmc":
            if self.dancer > len(dancers):
                return self._none
            d = dancers[self.dancer - 1]
            return self._encode_vmc(pose.seconds, d.positions, d.quats, tracking)
        n = len(dancers)
        if n > self.capacity:  # a crew larger than prepared for: once, then as usual
            self._prepare(n)
        flats = self._flats
        flats[:n, 0] = pose.seconds
        flats[:n, 1] = pose.phase
        euler = self.needs_euler
        for k in range(n):
            d, row = dancers[k], flats[k]
            row[O_POS:O_QUAT] = d.positions.reshape(-1)
            row[O_QUAT:O_TRANS] = d.quats.reshape(-1)
            row[O_TRANS:O_EUL] = d.trans
            if euler and d.euler is not None:
                row[O_EUL:] = d.euler.reshape(-1)
        c = self._fcut[n]
        scratch = self._scratch[:c]
        np.take(self._flat_all, self._gather[:c], out=scratch, mode="clip")  # unbuffered
        self._f[self._fslots[:c]] = scratch
        ci = self._icut[n]
        if ci:
            self._i[self._islots[:ci]] = pose.frame
        return self._grams[n]

    def _vmc_setup(self, idx: dict[str, int]) -> None:
        """VMC: flat = [seconds, root pos (3), root quat (4), then per bone local pos (3)
        and quat (4)]; bundle 0 opens with OK and T and the root."""

        names = list(VMC_BONES)
        self._vmc_joints = np.array([idx[n] for n in names], np.intp)
        offsets = SMPL_SKELETON.offsets[self._vmc_joints].astype(np.float32) * VMC_POS_SIGN
        self._vmc = np.zeros(8 + 7 * len(names), ">f4")  # as the slots: copies, no casts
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
        self._vmc_grams = [t.buf for t, _ in self._bundles]
        self._vmc_scratch = [np.zeros(len(g), ">f4") for _, g in self._bundles]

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
        for n, (tmpl, gather) in enumerate(self._bundles):
            scratch = self._vmc_scratch[n]
            np.take(v, gather, out=scratch, mode="clip")  # unbuffered
            tmpl.fill(scratch, self._vmc_ok if n == 0 else None)
        return self._vmc_grams
