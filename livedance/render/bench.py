"""`livedance bench render`: offscreen frames per second of the default scene (a seed motion
dancing, beat accents on, default theme and camera) at 1280x720 and 1920x1080."""

from __future__ import annotations

import time

import numpy as np


def run_bench(frames: int = 240, sizes=((1280, 720), (1920, 1080))) -> dict:  # noqa: ANN001
    from livedance.model.defaults import load_seed
    from livedance.motion.motion import SmplMotion
    from livedance.render.offscreen import OffscreenStage
    from livedance.render.stage import StageFrame, StageSettings

    joints = SmplMotion.from_vector(load_seed("cmu05_02")).joints().astype(np.float32)
    out: dict = {"renderer": "", "offscreen_fps": {}, "frame_ms": {}, "msaa": {}}
    for w, h in sizes:
        off = OffscreenStage((w, h), StageSettings())
        out["renderer"] = off.ctx.info["GL_RENDERER"]
        for i in range(20):  # warm up: shader JIT, buffers
            off.draw(StageFrame(joints[i % len(joints)], beat_phase=(i % 30) / 30), 1 / 60)
        off.ctx.finish()
        times = []
        t_start = time.perf_counter()
        for i in range(frames):
            t0 = time.perf_counter()
            off.draw(StageFrame(joints[i % len(joints)], beat_phase=(i % 30) / 30,
                                time=i / 60), 1 / 60)
            off.ctx.finish()  # time each frame to completion, as a display would need it
            times.append((time.perf_counter() - t0) * 1000)
        total = time.perf_counter() - t_start
        key = f"{w}x{h}"
        out["offscreen_fps"][key] = round(frames / total, 1)
        out["frame_ms"][key] = {"p50": round(float(np.percentile(times, 50)), 2),
                                "p99": round(float(np.percentile(times, 99)), 2)}
        out["msaa"][key] = off.stage.samples
        off.release()
    return out


def format_bench(res: dict) -> str:
    lines = [f"renderer: {res['renderer']}"]
    for key, fps in res["offscreen_fps"].items():
        ms = res["frame_ms"][key]
        lines.append(f"  {key:>10s}: {fps:7.1f} FPS  (frame p50 {ms['p50']:.2f} ms, p99 "
                     f"{ms['p99']:.2f} ms, MSAA {res['msaa'][key]}x)")
    return "\n".join(lines)
