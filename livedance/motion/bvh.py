"""BVH (Biovision Hierarchy) reading and writing.

Reading accepts any skeleton and any per-joint channel order, including position channels
on non-root joints. Writing produces the dialect Blender, Maya and MotionBuilder all import:
tab-indented HIERARCHY, a ROOT with `Xposition Yposition Zposition Zrotation Yrotation
Xrotation`, every other joint with `Zrotation Yrotation Xrotation` (so R = Rz @ Ry @ Rx),
an `End Site` under each leaf, rotations in degrees, lengths in centimetres by default
(Maya's and MotionBuilder's native unit; in Blender import with scale 0.01 for metres).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.motion.kinematics import forward_kinematics
from livedance.motion.rotations import euler_to_matrix, matrix_to_euler
from livedance.motion.skeleton import Skeleton

_ROT = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
REST_JUMP_DEG = 20.0  # a rest frame before the capture jumps at least this far to frame 1
UNIT_SCALE = {"m": 1.0, "cm": 100.0, "mm": 1000.0}
# What a BVH file may declare, checked before the work it sizes (a crafted 5 KB file can
# otherwise ask for gigabytes): joints, channels per joint, frames, values in the motion
# table (frames x channels), and the frame time (100 kHz to one frame in 10 s).
MAX_JOINTS = 1000
MAX_JOINT_CHANNELS = 6
MAX_FRAMES = 1_000_000
MAX_VALUES = 20_000_000
FRAME_TIME_RANGE = (1e-5, 10.0)


@dataclass
class BvhMotion:
    """A BVH file in memory: skeleton, channels per joint and the motion table (F, C)."""

    skeleton: Skeleton
    channels: list[tuple[str, ...]]
    motion: np.ndarray
    frame_time: float
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    dropped_rest_frame: bool = False  # read_bvh found a rest pose before the motion

    @property
    def num_frames(self) -> int:
        return self.motion.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def _columns(self) -> list[int]:
        starts, n = [], 0
        for ch in self.channels:
            starts.append(n)
            n += len(ch)
        return starts

    def local_rotations(self) -> np.ndarray:
        """(F, J, 3, 3) local rotations from each joint's rotation channels, in file order."""
        f, j = self.num_frames, self.skeleton.num_joints
        rots = np.broadcast_to(np.eye(3), (f, j, 3, 3)).copy()
        for k, (start, chans) in enumerate(zip(self._columns(), self.channels, strict=True)):
            cols = [start + i for i, c in enumerate(chans) if c in _ROT]
            if cols:
                order = "".join(_ROT[chans[c - start]] for c in cols)
                vals = self.motion[:, cols]
                # Fewer than 3 rotation channels: compose just those (pad with zero angles).
                if len(order) < 3:
                    rest = [a for a in "XYZ" if a not in order]
                    order += "".join(rest[: 3 - len(order)])
                    vals = np.concatenate([vals, np.zeros((f, 3 - len(cols)))], axis=1)
                rots[:, k] = euler_to_matrix(vals, order, degrees=True)
        return rots

    def local_translations(self) -> np.ndarray:
        """(F, J, 3) translations from position channels (zero where a joint has none)."""
        out = np.zeros((self.num_frames, self.skeleton.num_joints, 3))
        for k, (start, chans) in enumerate(zip(self._columns(), self.channels, strict=True)):
            for i, c in enumerate(chans):
                if c in _POS:
                    out[:, k, _POS[c]] = self.motion[:, start + i]
        return out

    def forward_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """World joint positions (F, J, 3) and rotations, in the file's own units."""
        lt = self.local_translations()
        return forward_kinematics(
            self.local_rotations(),
            lt[:, 0],
            self.skeleton,
            local_translations=np.concatenate([np.zeros_like(lt[:, :1]), lt[:, 1:]], axis=1),
        )


def _error(path: Path, line: int, msg: str) -> InputError:
    return InputError(f"{path}: line {line}: {msg}")


def read_bvh(path: str | Path, drop_rest_frame: bool = True) -> BvhMotion:
    """A BVH file; a rest pose a conversion put before the motion (`rest_first_frame`) is
    dropped unless `drop_rest_frame` is False."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    lines = text.splitlines()
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_sites: dict[int, np.ndarray] = {}
    stack: list[int] = []  # open joints; -2 marks an open End Site
    pending: int | None = None  # joint whose "{" is expected next
    i = 0
    if not lines or lines[0].strip() != "HIERARCHY":
        raise _error(path, 1, "not a BVH file (expected HIERARCHY on the first line)")
    i = 1
    while i < len(lines):
        tok = lines[i].split()
        ln = i + 1
        i += 1
        if not tok:
            continue
        key = tok[0]
        if key in ("ROOT", "JOINT"):
            if len(tok) < 2:
                raise _error(path, ln, f"{key} without a name")
            if (key == "ROOT") != (not stack):
                raise _error(
                    path,
                    ln,
                    "ROOT must be the outermost joint (one ROOT per file)"
                    if key == "ROOT"
                    else "JOINT outside of the ROOT block",
                )
            if stack and stack[-1] == -2:
                raise _error(path, ln, "JOINT inside an End Site")
            if len(names) >= MAX_JOINTS:
                raise _error(path, ln, f"more than {MAX_JOINTS} joints")
            names.append(" ".join(tok[1:]))
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            pending = len(names) - 1
        elif key == "End":
            if not stack or stack[-1] == -2:
                raise _error(path, ln, "End Site outside of a joint")
            pending = -2
        elif key == "{":
            if pending is None:
                raise _error(path, ln, "unexpected '{'")
            stack.append(pending)
            pending = None
        elif key == "}":
            if not stack:
                raise _error(path, ln, "unbalanced '}'")
            stack.pop()
        elif key == "OFFSET":
            try:
                vals = [float(v) for v in tok[1:4]]
            except ValueError:
                raise _error(
                    path, ln, f"OFFSET values are not numbers: {' '.join(tok[1:])}"
                ) from None
            if len(vals) != 3 or not np.all(np.isfinite(vals)):
                raise _error(path, ln, "OFFSET needs 3 finite numbers")
            if not stack:
                raise _error(path, ln, "OFFSET outside of a joint")
            if stack[-1] == -2:
                end_sites[stack[-2]] = np.array(vals)
            else:
                offsets[stack[-1]] = vals
        elif key == "CHANNELS":
            if not stack or stack[-1] == -2:
                raise _error(path, ln, "CHANNELS outside of a joint")
            try:
                n = int(tok[1])
            except (IndexError, ValueError):
                raise _error(path, ln, "CHANNELS needs a count") from None
            chans = tuple(tok[2:])
            if len(chans) != n:
                raise _error(path, ln, f"CHANNELS says {n} but lists {len(chans)}")
            if n > MAX_JOINT_CHANNELS:
                raise _error(path, ln, f"{n} CHANNELS; a joint has at most {MAX_JOINT_CHANNELS}")
            bad = [c for c in chans if c not in _ROT and c not in _POS]
            if bad:
                raise _error(path, ln, f"unknown channel {bad[0]!r}")
            channels[stack[-1]] = chans
        elif key == "MOTION":
            break
        else:
            raise _error(path, ln, f"unexpected {key[:40]!r} in HIERARCHY")
    else:
        raise InputError(f"{path}: no MOTION section (file truncated?)")
    if stack:
        raise InputError(f"{path}: HIERARCHY ends with {len(stack)} unclosed '{{'")
    if not names:
        raise InputError(f"{path}: HIERARCHY holds no joints")

    def header(prefix: str) -> str:
        nonlocal i
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines) or not lines[i].strip().startswith(prefix):
            raise _error(path, i + 1, f"expected '{prefix}' after MOTION (file truncated?)")
        i += 1
        return lines[i - 1].strip()[len(prefix) :].strip()

    try:
        n_frames = int(header("Frames:"))
        frame_time = float(header("Frame Time:"))
    except ValueError:
        raise _error(path, i, "Frames/Frame Time is not a number") from None
    if n_frames < 0 or not np.isfinite(frame_time) or frame_time <= 0:
        raise _error(path, i, f"bad Frames ({n_frames}) or Frame Time ({frame_time})")
    if not FRAME_TIME_RANGE[0] <= frame_time <= FRAME_TIME_RANGE[1]:
        raise _error(
            path,
            i,
            f"Frame Time {frame_time:g} s is out of range "
            f"({FRAME_TIME_RANGE[0]:g} to {FRAME_TIME_RANGE[1]:g} s)",
        )
    n_chan = sum(len(c) for c in channels)
    if n_frames > MAX_FRAMES or n_frames * n_chan > MAX_VALUES:
        raise _error(
            path,
            i,
            f"{n_frames} frames of {n_chan} channels: at most {MAX_FRAMES} frames and "
            f"{MAX_VALUES} values",
        )
    rows = [ln for ln in lines[i:] if ln.strip()]
    if len(rows) < n_frames:
        raise InputError(
            f"{path}: declares {n_frames} frames but holds {len(rows)} (file truncated?)"
        )
    rows = rows[:n_frames]
    counts = [len(r.split()) for r in rows]
    for k, c in enumerate(counts):
        if c != n_chan:
            raise InputError(
                f"{path}: frame {k} has {c} values, expected {n_chan} (one per channel)"
            )
    try:
        motion = np.array(" ".join(rows).split(), dtype=np.float64).reshape(n_frames, n_chan)
    except ValueError:
        raise InputError(f"{path}: MOTION holds values that are not numbers") from None
    nonfinite = ~np.isfinite(motion)
    if nonfinite.any():
        raise InputError(
            f"{path}: MOTION holds NaN/inf (first at frame {int(np.argwhere(nonfinite)[0][0])})"
        )
    try:
        skeleton = Skeleton(tuple(names), tuple(parents), np.array(offsets))
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
    bvh = BvhMotion(skeleton, channels, motion, frame_time, end_sites)
    if drop_rest_frame and rest_first_frame(bvh):
        bvh.motion = bvh.motion[1:]
        bvh.dropped_rest_frame = True
    return bvh


def _rot_columns(bvh: BvhMotion) -> np.ndarray:
    cols, n = [], 0
    for ch in bvh.channels:
        cols += [n + i for i, c in enumerate(ch) if c in _ROT]
        n += len(ch)
    return np.array(cols, int)


def rest_first_frame(bvh: BvhMotion) -> bool:
    """Whether frame 0 is a rest (T-)pose put before the capture by a conversion, not part
    of the motion: most of its rotation channels are exactly 0 and every one a whole
    number of degrees, where the next frame's are not, and it jumps to that frame by
    more than REST_JUMP_DEG in some channel (CMU subject 05's files all start so; a clip
    whose first frame happens to rest is left alone unless it also jumps)."""
    if bvh.num_frames < 3:
        return False
    cols = _rot_columns(bvh)
    if not len(cols):
        return False
    r0, r1 = bvh.motion[0, cols], bvh.motion[1, cols]
    rest_like = np.mean(r0 == 0.0) >= 0.75 and bool(np.all(r0 == np.round(r0)))
    moving = np.mean(r1 == 0.0) < 0.5
    return rest_like and moving and float(np.abs(r1 - r0).max()) > REST_JUMP_DEG


def bvh_from_rotations(
    skeleton: Skeleton,
    rotations: np.ndarray,
    root_position: np.ndarray,
    frame_time: float,
    unit: str = "cm",
    end_site_length: float = 0.1,
) -> BvhMotion:
    """Build a writable BvhMotion from local rotations (F, J, 3, 3) and root positions (F, 3)
    in metres. Lengths are converted to `unit`; leaves get an End Site along their bone."""
    scale = UNIT_SCALE[unit]
    f, j = rotations.shape[:2]
    euler = matrix_to_euler(rotations, "ZYX", degrees=True)  # (F, J, 3)
    channels: list[tuple[str, ...]] = [
        ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
    ]
    channels += [("Zrotation", "Yrotation", "Xrotation")] * (j - 1)
    ends = {}
    for k in range(j):
        if not skeleton.children(k):
            d = np.asarray(skeleton.offsets[k], dtype=np.float64)
            n = np.linalg.norm(d)
            ends[k] = (d / n if n > 1e-9 else np.array([0.0, 1.0, 0.0])) * end_site_length * scale
    # The root offset is written as-is; its motion is carried by the position channels.
    skel = skeleton.scaled(scale)
    offsets = np.array(skel.offsets)
    offsets[0] = 0.0
    skel = Skeleton(skel.names, skel.parents, offsets)
    root_abs = (np.asarray(root_position) + np.asarray(skeleton.offsets[0])) * scale
    cols = [root_abs] + [euler[:, k] for k in range(j)]
    return BvhMotion(skel, channels, np.concatenate(cols, axis=1), frame_time, ends)


def _depth_first(sk: Skeleton) -> list[int]:
    order: list[int] = []
    stack = [0]
    while stack:
        k = stack.pop()
        order.append(k)
        stack.extend(reversed(sk.children(k)))
    return order


def write_bvh(bvh: BvhMotion, path: str | Path) -> None:
    sk = bvh.skeleton
    out: list[str] = ["HIERARCHY"]

    def fmt(v: np.ndarray) -> str:
        return " ".join(f"{x:.6f}" for x in v)

    def emit(k: int, depth: int) -> None:
        ind = "\t" * depth
        out.append(f"{ind}{'ROOT' if k == 0 else 'JOINT'} {sk.names[k]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {fmt(np.asarray(sk.offsets[k]))}")
        ch = bvh.channels[k]
        out.append(f"{ind}\tCHANNELS {len(ch)} {' '.join(ch)}")
        kids = sk.children(k)
        for c in kids:
            emit(c, depth + 1)
        if not kids:
            end = bvh.end_sites.get(k, np.zeros(3))
            out.extend(
                [f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {fmt(end)}", f"{ind}\t}}"]
            )
        out.append(f"{ind}}}")

    emit(0, 0)
    # Columns follow the order joints appear in the file (depth first), which need not
    # be the skeleton's index order (SMPL's is breadth first).
    starts = bvh._columns()
    order = _depth_first(sk)
    cols = (
        np.concatenate([np.arange(starts[k], starts[k] + len(bvh.channels[k])) for k in order])
        if order
        else np.arange(0)
    )
    motion = bvh.motion[:, cols]
    out.append("MOTION")
    out.append(f"Frames: {bvh.num_frames}")
    out.append(f"Frame Time: {bvh.frame_time:.8f}")
    body = "\n".join(" ".join(f"{x:.6f}" for x in row) for row in motion)
    Path(path).write_text("\n".join(out) + "\n" + body + ("\n" if body else ""))
