"""`livedance bench model`: per-step latency of each preset at batch 1 on this machine,
for onnxruntime fp32, onnxruntime int8 and torch eager with the same (random) weights,
the frame rates each sustains at strides 1-20, and the weight sizes."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from livedance.model.config import load_model_config
from livedance.model.runtime import FactRuntime
from livedance.progress import say


def _time(fn, reps: int, warmup: int = 2) -> dict[str, float]:
    for _ in range(warmup):
        fn()
    ts = np.empty(reps)
    for i in range(reps):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    ts *= 1000
    return {
        "p50": round(float(np.percentile(ts, 50)), 2),
        "p99": round(float(np.percentile(ts, 99)), 2),
    }


def bench_preset(name: str, reps: int) -> dict:
    import torch

    from livedance.model.export import export_onnx, identity_norm
    from livedance.model.fact import FACT, FactIO

    torch.manual_seed(0)
    cfg = load_model_config(name)
    model = FACT(cfg).eval()
    norm = identity_norm(cfg)
    rng = np.random.default_rng(0)
    motion = rng.normal(size=(cfg.motion_frames, cfg.motion_dim)).astype(np.float32)
    audio = rng.normal(size=(cfg.audio_frames, cfg.audio_dim)).astype(np.float32)
    with tempfile.TemporaryDirectory() as td:
        fp32, int8 = export_onnx(model, norm, Path(td) / f"{name}.onnx", int8=True)
        sizes = {
            "fp32": round(fp32.stat().st_size / 2**20, 2),
            "int8": round(int8.stat().st_size / 2**20, 2),
        }
        # As the live engine runs it: one intra-op thread, no spinning.
        rt32, rt8 = (
            FactRuntime(fp32, threads=1, spin=False),
            FactRuntime(int8, threads=1, spin=False),
        )
        step = {
            "onnx_fp32": _time(lambda: rt32.predict(motion, audio), reps),
            "onnx_int8": _time(lambda: rt8.predict(motion, audio), reps),
        }
    wrapped = FactIO(model, norm).eval()
    tm, ta = torch.from_numpy(motion)[None], torch.from_numpy(audio)[None]

    def eager() -> None:
        with torch.no_grad():
            wrapped(tm, ta)

    step["torch_eager"] = _time(eager, reps)
    best = min(("onnx_fp32", "onnx_int8"), key=lambda k: step[k]["p99"])
    strides = range(1, cfg.n_pred + 1)  # every stride the forecast allows
    max_fps = {str(k): round(1000.0 * k / step[best]["p99"], 1) for k in strides}
    realtime = next((k for k in strides if 1000.0 * k / step[best]["p99"] >= 60.0), None)
    return {
        "params": int(model.num_params()),
        "weights_mb": sizes,
        "step_ms": step,
        "max_fps": max_fps,
        "max_fps_path": best,
        "realtime_stride": realtime,
        "onnx_speedup_vs_torch": round(step["torch_eager"]["p50"] / step[best]["p50"], 2),
    }


def run_bench(presets: list[str] | None = None, quick: bool = False) -> dict:
    import torch

    torch.set_num_threads(1)  # the same one thread as the onnxruntime rows
    presets = presets or ["live", "paper"]
    out = {}
    for name in presets:
        reps = 5 if name == "paper" else (10 if quick else 60)
        say(f"bench model: preset {name}")
        out[name] = bench_preset(name, reps)
    return {"presets": out}


def format_bench(res: dict) -> str:
    lines = []
    for name, r in res["presets"].items():
        s = r["step_ms"]
        lines.append(
            f"{name}: {r['params'] / 1e6:.1f} M params, weights {r['weights_mb']['fp32']}"
            f" MB fp32 / {r['weights_mb']['int8']} MB int8"
        )
        for k in ("onnx_fp32", "onnx_int8", "torch_eager"):
            lines.append(f"  step {k:12s} p50 {s[k]['p50']:8.2f} ms  p99 {s[k]['p99']:8.2f} ms")
        fps = ", ".join(f"stride {k}: {v}" for k, v in r["max_fps"].items())
        lines.append(f"  max fps ({r['max_fps_path']}): {fps}")
        lines.append(
            f"  smallest stride for 60 FPS: {r['realtime_stride']}; onnx vs torch "
            f"eager: {r['onnx_speedup_vs_torch']}x"
        )
    return "\n".join(lines)
