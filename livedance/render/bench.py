"""`livedance bench render`: offscreen frames per second of the default scene (a seed motion
dancing, beat accents on, default theme and camera) at 1280x720 and 1920x1080, and the
render scale the window's frame budget settles on at each size (render/budget.py), with
the largest scale that still draws 60 FPS; then the same for each shipped avatar (the
skinned mannequins), with its frame time as a ratio to the capsules' at the same scale
(the scale the budget picks for the avatar); then a crew of mannequins (1, 4 and 8 dancing
in a line, the camera framing them all) at 1280x720 and full scale, each crew's median
frame time and its ratio to one dancer's."""

from __future__ import annotations

import time

import numpy as np

from livedance.model.defaults import load_seed
from livedance.motion.motion import SmplMotion
from livedance.motion.rotations import matrix_to_quaternion
from livedance.progress import say
from livedance.render.avatar import BUILTIN, CAPSULES
from livedance.render.budget import STEP, FrameBudget
from livedance.render.offscreen import OffscreenStage
from livedance.render.stage import StageFrame, StageSettings

TARGET_FPS = 60.0
CREW_SPACING = 1.8  # m between neighbours in the crew's line (the [crew] default)


def crew_line(
    joints: np.ndarray, quats: np.ndarray | None, i: int, n: int, spacing: float = CREW_SPACING
) -> tuple[tuple[np.ndarray, np.ndarray | None], ...]:
    """A crew of `n` at frame `i`: dancer k dances `joints` (T, 24, 3) 17 k frames on,
    its pelvis moved to its place in a line along x (centred on the origin)."""
    out = []
    for k in range(n):
        f = (i + 17 * k) % len(joints)
        p = joints[f].copy()
        p[:, [0, 2]] -= p[0, [0, 2]]
        p[:, 0] += (k - (n - 1) / 2) * spacing
        out.append((p, None if quats is None else quats[f]))
    return tuple(out)


def _timed_crew(off, joints, quats, n: int, frames: int, start: int = 0) -> list[float]:
    """Frame times (ms, to completion) of a crew of `n` (n = 1: a solo show's frame)."""
    times = []
    for i in range(start, start + frames):
        crew = crew_line(joints, quats, i, n)
        t0 = time.perf_counter()
        off.stage.draw(
            StageFrame(
                crew[0][0],
                quats=crew[0][1],
                crew=crew if n > 1 else (),
                beat_phase=(i % 30) / 30,
                time=i / 60,
            ),
            off.fbo,
            1 / 60,
        )
        off.ctx.finish()
        times.append((time.perf_counter() - t0) * 1000)
    return times


def crew_bench(
    frames: int = 120,
    crews: tuple[int, ...] = (1, 4, 8),
    size: tuple[int, int] = (1280, 720),
    avatar: str = "mannequin",
    motion: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict:
    """{n: {frame_ms_p50, frame_ms_p90, ratio_to_solo}}: the stage drawing a crew of n at
    full scale, `frames` frames each, in interleaved blocks so that the machine's other
    load falls on every crew alike."""
    if motion is None:
        m = SmplMotion.from_vector(load_seed("cmu05_02"))
        motion = m.joints().astype(np.float32), matrix_to_quaternion(m.rotations).astype(np.float32)
    joints, quats = motion
    stages = {n: OffscreenStage(size, StageSettings(avatar=avatar)) for n in crews}
    try:
        times: dict[int, list[float]] = {n: [] for n in crews}
        for n, off in stages.items():  # warm up: shader JIT; the camera settles on the crew
            for i in range(120):
                c = crew_line(joints, None, i, n)
                off.stage.rig.update(c[0][0][0], 0.0, 1 / 60, np.array([x[0][0] for x in c]))
            _timed_crew(off, joints, quats, n, 10)
        blocks = 4
        for b in range(blocks):
            for n, off in stages.items():
                k = max(1, frames // blocks)
                times[n] += _timed_crew(off, joints, quats, n, k, b * k)
    finally:
        for off in stages.values():
            off.release()
    solo = float(np.median(times[crews[0]]))
    return {
        str(n): {
            "frame_ms_p50": round(float(np.median(t)), 2),
            "frame_ms_p90": round(float(np.percentile(t, 90)), 2),
            "ratio_to_solo": round(float(np.median(t)) / max(solo, 1e-3), 2),
        }
        for n, t in times.items()
    }


def _timed(
    off,
    joints: np.ndarray,
    frames: int,
    scale: float,
    start: int = 0,
    quats: np.ndarray | None = None,
) -> list[float]:
    """Frame times (ms, each to completion, as a display would need it) at `scale`;
    `quats` (T, 24, 4): the local rotations the engine sends with each pose."""

    times = []
    for i in range(start, start + frames):
        t0 = time.perf_counter()
        k = i % len(joints)
        q = None if quats is None else quats[k]
        off.stage.draw_scaled(
            StageFrame(joints[k], quats=q, beat_phase=(i % 30) / 30, time=i / 60),
            off.fbo,
            off.size,
            scale,
            1 / 60,
        )
        off.ctx.finish()
        times.append((time.perf_counter() - t0) * 1000)
    return times


def _budget_scale(off, joints, quats, frames: int) -> FrameBudget:
    """What the window's budget settles on (a 60 Hz display), fed these frame times."""
    budget = FrameBudget(max_fps=TARGET_FPS)
    for i in range(max(frames, 240)):
        budget.frame_done(_timed(off, joints, 1, budget.scale, i, quats)[0])
    return budget


def run_bench(
    frames: int = 240,
    sizes=((1280, 720), (1920, 1080)),
    avatars: tuple[str, ...] = tuple(BUILTIN),
    crews: tuple[int, ...] = (1, 4, 8),
) -> dict:
    motion = SmplMotion.from_vector(load_seed("cmu05_02"))
    joints = motion.joints().astype(np.float32)
    quats = matrix_to_quaternion(motion.rotations).astype(np.float32)
    out: dict = {
        "renderer": "",
        "offscreen_fps": {},
        "frame_ms": {},
        "msaa": {},
        "scale_for_60fps": {},
        "auto_scale": {},
        "avatars": {},
        "crew": {},
    }
    for w, h in sizes:
        say(f"bench render: {w}x{h}")
        off = OffscreenStage((w, h), StageSettings(avatar=CAPSULES))
        out["renderer"] = off.ctx.info["GL_RENDERER"]
        _timed(off, joints, 20, 1.0)  # warm up: shader JIT, buffers
        t_start = time.perf_counter()
        times = _timed(off, joints, frames, 1.0)
        total = time.perf_counter() - t_start
        key = f"{w}x{h}"
        out["offscreen_fps"][key] = round(frames / total, 1)
        out["frame_ms"][key] = {
            "p50": round(float(np.percentile(times, 50)), 2),
            "p99": round(float(np.percentile(times, 99)), 2),
        }
        out["msaa"][key] = off.stage.samples
        # The largest scale (1/8 steps) whose frames sustain 60 FPS.
        scale, fps = 1.0, out["offscreen_fps"][key]
        n = max(30, frames // 4)
        while fps < TARGET_FPS and scale - STEP >= 0.25 - 1e-9:
            scale -= STEP
            fps = round(1000.0 / float(np.mean(_timed(off, joints, n, scale))), 1)
        out["scale_for_60fps"][key] = {
            "scale": scale,
            "fps": fps,
            "reaches_60": bool(fps >= TARGET_FPS),
        }
        budget = _budget_scale(off, joints, None, frames)
        out["auto_scale"][key] = {
            "scale": budget.scale,
            "frame_ms": round(budget.frame_ms, 2),
            "fps_possible": round(1000.0 / max(budget.frame_ms, 1e-3), 1),
        }
        for name in avatars:
            say(f"bench render: {w}x{h}, avatar {name}")
            av = OffscreenStage((w, h), StageSettings(avatar=name), ctx=None)
            _timed(av, joints, 20, 1.0, quats=quats)
            full = _timed(av, joints, frames, 1.0, quats=quats)
            ab = _budget_scale(av, joints, quats, frames)
            n = max(60, frames // 2)
            # Both at the avatar's scale, interleaved in blocks so that the machine's
            # other load falls on both alike.
            a_ms, c_ms = [], []
            for b in range(4):
                a_ms += _timed(av, joints, n // 4, ab.scale, b * n, quats)
                c_ms += _timed(off, joints, n // 4, ab.scale, b * n)
            a50, c50 = float(np.median(a_ms)), float(np.median(c_ms))
            out["avatars"].setdefault(name, {})[key] = {
                "triangles": int(av.stage.avatar.triangles) if av.stage.avatar else 0,
                "fps": round(1000.0 / max(float(np.mean(full)), 1e-3), 1),
                "frame_ms_p50": round(float(np.percentile(full, 50)), 2),
                "auto_scale": ab.scale,
                "auto_frame_ms": round(ab.frame_ms, 2),
                "fps_at_auto_scale": round(1000.0 / max(float(np.mean(a_ms)), 1e-3), 1),
                "capsules_ms_at_that_scale": round(c50, 2),
                "ratio_to_capsules": round(a50 / max(c50, 1e-3), 2),
            }
            av.release()
        off.release()
    if crews:
        w, h = sizes[0]
        say(f"bench render: {w}x{h}, crews of {', '.join(map(str, crews))} mannequins")
        out["crew"] = {
            "size": f"{w}x{h}",
            "avatar": "mannequin",
            "dancers": crew_bench(
                max(40, frames // 2), crews, (w, h), "mannequin", (joints, quats)
            ),
        }
    return out


def format_bench(res: dict) -> str:
    lines = [f"renderer: {res['renderer']}"]
    for key, fps in res["offscreen_fps"].items():
        ms = res["frame_ms"][key]
        s60, auto = res["scale_for_60fps"][key], res["auto_scale"][key]
        lines.append(
            f"  {key:>10s}: {fps:7.1f} FPS  (frame p50 {ms['p50']:.2f} ms, p99 "
            f"{ms['p99']:.2f} ms, MSAA {res['msaa'][key]}x)"
        )
        lines.append(
            f"  {'':>10s}  60 FPS at render scale {s60['scale']:.3f} ({s60['fps']:.1f} "
            f"FPS{'' if s60['reaches_60'] else ': not reached'}); the window's "
            f"budget picks {auto['scale']:.3f} ({auto['frame_ms']:.1f} ms a frame)"
        )
    for name, per in res.get("avatars", {}).items():
        lines.append(f"  avatar {name}:")
        for key, a in per.items():
            lines.append(
                f"  {key:>10s}: {a['fps']:7.1f} FPS at full size (p50 {a['frame_ms_p50']:.2f} "
                f"ms, {a['triangles']} triangles); the budget picks {a['auto_scale']:.3f}, "
                f"{a['fps_at_auto_scale']:.1f} FPS there, {a['ratio_to_capsules']:.2f}x the "
                f"capsules' frame time at that scale ({a['capsules_ms_at_that_scale']:.2f} ms)"
            )
    crew = res.get("crew") or {}
    if crew:
        lines.append(f"  a crew of {crew['avatar']}s at {crew['size']}, full scale:")
        for n, c in crew["dancers"].items():
            lines.append(
                f"  {n:>4s} dancing: frame p50 {c['frame_ms_p50']:.2f} ms (p90 "
                f"{c['frame_ms_p90']:.2f}), {c['ratio_to_solo']:.2f}x one dancer's"
            )
    return "\n".join(lines)
