"""`livedance info`: describe what a motion, audio or model file holds."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from livedance.audio.filesource import unreadable_audio
from livedance.errors import InputError
from livedance.model.runtime import read_metadata
from livedance.motion.bvh import read_bvh
from livedance.motion.files import load_motion
from livedance.motion.retarget import BUILTIN_MAPS, detect_map

AUDIO_EXTS = (".wav", ".flac", ".ogg", ".mp3", ".aif", ".aiff")


def describe_file(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    ext = path.suffix.lower()
    if ext == ".bvh":
        return _describe_bvh(path)
    if ext in (".pkl", ".npz"):
        return _describe_smpl(path)
    if ext in AUDIO_EXTS:
        return _describe_audio(path)
    if ext == ".onnx":
        return _describe_onnx(path)
    raise InputError(
        f"{path}: unknown file type {ext or '(none)'}; livedance reads motion "
        f"(.bvh .pkl .npz), audio ({' '.join(AUDIO_EXTS)}) and models (.onnx)"
    )


def _motion_stats(joints: np.ndarray) -> dict[str, Any]:
    pelvis = joints[:, 0]
    return {
        "pelvis_height_m": [
            round(float(pelvis[:, 1].min()), 3),
            round(float(pelvis[:, 1].max()), 3),
        ],
        "root_travel_m": round(float(np.linalg.norm(pelvis[-1] - pelvis[0])), 3),
        "lowest_joint_y_m": round(float(joints[..., 1].min()), 3),
    }


def _describe_smpl(path: Path) -> dict[str, Any]:
    m = load_motion(path)
    return {
        "file": str(path),
        "kind": "motion",
        "format": "AIST++ pkl" if path.suffix.lower() == ".pkl" else "livedance npz",
        "skeleton": "SMPL 24 joints",
        "frames": len(m),
        "fps": m.fps,
        "duration_s": round(m.duration, 3),
        **_motion_stats(m.joints()),
    }


def _describe_bvh(path: Path) -> dict[str, Any]:
    b = read_bvh(path)
    found = detect_map(b.skeleton)
    name = next((k for k, v in BUILTIN_MAPS.items() if v is found), None)
    pos, _ = b.forward_kinematics()
    return {
        "file": str(path),
        "kind": "motion",
        "format": "BVH",
        "joints": b.skeleton.num_joints,
        "joint_names": list(b.skeleton.names),
        "channels": int(sum(len(c) for c in b.channels)),
        "frames": b.num_frames,
        "fps": round(b.fps, 4),
        "duration_s": round(b.num_frames * b.frame_time, 3),
        "retarget_map": name or "none (give --map to convert)",
        "height_units": round(float(np.ptp(b.skeleton.rest_positions()[:, 1])), 3),
    }


def _describe_audio(path: Path) -> dict[str, Any]:
    import soundfile as sf

    try:
        info = sf.info(str(path))
    except (RuntimeError, sf.LibsndfileError) as exc:
        raise unreadable_audio(path, exc) from None
    return {
        "file": str(path),
        "kind": "audio",
        "format": f"{info.format} {info.subtype}",
        "sample_rate": info.samplerate,
        "channels": info.channels,
        "frames": info.frames,
        "duration_s": round(info.duration, 3),
    }


def _describe_onnx(path: Path) -> dict[str, Any]:
    import onnxruntime as ort

    try:
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own untyped errors
        raise InputError(f"{path}: not a loadable ONNX model ({exc})") from None
    meta = sess.get_modelmeta()
    out = {
        "file": str(path),
        "kind": "model",
        "producer": meta.producer_name,
        "inputs": {i.name: i.shape for i in sess.get_inputs()},
        "outputs": {o.name: o.shape for o in sess.get_outputs()},
    }
    custom = dict(meta.custom_metadata_map)
    if "livedance_format" in custom:
        info = read_metadata(custom, str(path))
        cfg = info.config
        out.update(
            {
                "format_version": info.format_version,
                "preset": cfg.name,
                "alignment": cfg.alignment,
                "fps": cfg.fps,
                "size": f"hidden {cfg.hidden}, heads {cfg.heads}, layers "
                f"{cfg.audio_layers}/{cfg.motion_layers}/{cfg.cross_layers}",
                "windows": f"motion {cfg.motion_frames}, audio {cfg.audio_frames}, "
                f"predicts {cfg.n_pred}"
                + (
                    f" ({cfg.frames_per_token} frames per token)"
                    if cfg.frames_per_token > 1
                    else ""
                ),
                "styles": ", ".join(cfg.styles) or "none",
                "hypotheses": f"{cfg.hypotheses}"
                + (" (the vigour input picks one)" if cfg.hypotheses > 1 else ""),
                **{k: v for k, v in info.extra.items()},
            }
        )
    else:
        out["metadata"] = "none (not a livedance model)"
    return out


def format_info(info: dict[str, Any]) -> str:
    width = max(len(k) for k in info)
    lines = []
    for k, v in info.items():
        if isinstance(v, list) and len(v) > 8:
            v = ", ".join(map(str, v))
        lines.append(f"{k:<{width}}  {v}")
    return "\n".join(lines)
