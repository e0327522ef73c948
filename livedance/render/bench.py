"""`livedance bench render`: offscreen frames per second of the default scene (a seed motion
dancing, beat accents on, default theme and camera) at 1280x720 and 1920x1080, and the
render scale the window's frame budget settles on at each size (render/budget.py), with
the largest scale that still draws 60 FPS."""

from __future__ import annotations

import time

import numpy as np

from livedance.model.defaults import load_seed
from livedance.motion.motion import SmplMotion
from livedance.progress import say
from livedance.render.budget import STEP, FrameBudget
from livedance.render.offscreen import OffscreenStage
from livedance.render.stage import StageFrame, StageSettings

TARGET_FPS = 60.0


def _timed(off, joints: np.ndarray, frames: int, scale: float, start: int = 0) -> list[float]:
    """Frame times (ms, each to completion, as a display would need it) at `scale`."""

    times = []
    for i in range(start, start + frames):
        t0 = time.perf_counter()
        off.stage.draw_scaled(
            StageFrame(joints[i % len(joints)], beat_phase=(i % 30) / 30, time=i / 60),
            off.fbo,
            off.size,
            scale,
            1 / 60,
        )
        off.ctx.finish()
        times.append((time.perf_counter() - t0) * 1000)
    return times


def run_bench(frames: int = 240, sizes=((1280, 720), (1920, 1080))) -> dict:
    joints = SmplMotion.from_vector(load_seed("cmu05_02")).joints().astype(np.float32)
    out: dict = {
        "renderer": "",
        "offscreen_fps": {},
        "frame_ms": {},
        "msaa": {},
        "scale_for_60fps": {},
        "auto_scale": {},
    }
    for w, h in sizes:
        say(f"bench render: {w}x{h}")
        off = OffscreenStage((w, h), StageSettings())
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
        # What the window's budget settles on (a 60 Hz display), fed these frame times.
        budget = FrameBudget(max_fps=TARGET_FPS)
        for i in range(max(frames, 240)):
            budget.frame_done(_timed(off, joints, 1, budget.scale, i)[0])
        out["auto_scale"][key] = {
            "scale": budget.scale,
            "frame_ms": round(budget.frame_ms, 2),
            "fps_possible": round(1000.0 / max(budget.frame_ms, 1e-3), 1),
        }
        off.release()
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
    return "\n".join(lines)
