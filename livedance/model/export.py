"""Export a trained FACT to ONNX for the live runtime, with normalisation baked into the
graph and the config, normalisation, alignment and fps in the file's metadata.
Optionally a dynamically quantised int8 copy (onnxruntime.quantization)."""

from __future__ import annotations

import json
import logging
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from livedance.errors import InputError
from livedance.model.config import FactConfig
from livedance.model.fact import FACT, FactIO
from livedance.model.runtime import FORMAT_VERSION, read_metadata


def identity_norm(cfg: FactConfig) -> dict[str, np.ndarray]:
    norm = {
        "motion_mean": np.zeros(cfg.motion_dim, np.float32),
        "motion_std": np.ones(cfg.motion_dim, np.float32),
        "audio_mean": np.zeros(cfg.audio_dim, np.float32),
        "audio_std": np.ones(cfg.audio_dim, np.float32),
    }
    if cfg.takes_vigour:  # the vigour measure's units (the choice of hypothesis needs them)
        norm |= {
            "velocity_std": np.ones(cfg.motion_dim, np.float32),
            "vigour_mean": np.float32(0.0),
            "vigour_std": np.float32(1.0),
        }
    return norm


def metadata(cfg: FactConfig, norm: dict[str, np.ndarray], extra: dict[str, Any]) -> dict:
    return {
        "livedance_format": str(FORMAT_VERSION),
        "config": json.dumps(cfg.to_dict()),
        "normalization": json.dumps({k: np.asarray(v).tolist() for k, v in norm.items()}),
        "alignment": cfg.alignment,
        "fps": str(cfg.fps),
        "extra": json.dumps(extra),
    }


def _set_metadata(path: Path, meta: dict[str, str]) -> None:
    import onnx

    proto = onnx.load(str(path))
    del proto.metadata_props[:]
    for k, v in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.save(proto, str(path))


def export_onnx(
    model: FACT,
    norm: dict[str, np.ndarray],
    out: str | Path,
    int8: bool = False,
    extra: dict[str, Any] | None = None,
) -> list[Path]:
    """Write `out` (fp32) and, with `int8`, `out` with an `.int8.onnx` suffix. The batch
    dimension is dynamic, the audio's apart (1 or the motion's). Returns the written
    paths."""
    out = Path(out)
    cfg = model.cfg
    wrapped = FactIO(model, norm).eval()
    motion = torch.zeros(1, cfg.motion_frames, cfg.motion_dim)
    motion[:, :, 3:] = torch.eye(3).repeat(24, 1, 1).reshape(-1)  # rest pose: a real frame
    audio = torch.zeros(1, cfg.audio_frames, cfg.audio_dim)
    kwargs: dict[str, torch.Tensor] = {}
    names = ["motion", "audio"]
    # The audio's batch is its own: 1 (a crew's one music window, encoded once and
    # broadcast in the graph) or the motion's (one window per row, as before).
    axes = {"motion": {0: "batch"}, "audio": {0: "audio_batch"}, "pred": {0: "batch"}}
    if cfg.styles:  # style index per batch row
        kwargs["style"] = torch.zeros(1, dtype=torch.long)
    if cfg.takes_vigour:  # vigour per batch row (conditioning or the choice of hypothesis)
        kwargs["vigour"] = torch.zeros(1)
    for name in kwargs:
        names.append(name)
        axes[name] = {0: "batch"}
    args: tuple = (motion, audio, kwargs) if kwargs else (motion, audio)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".partial")  # never leave a half-written model behind
    with torch.no_grad(), warnings.catch_warnings():
        # The tracer warns about unpacking q, k, v from a tensor; shapes are fixed here.
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        # ... and that indexing by a tensor breaks for negative indices (the choice of
        # hypothesis indexes by argmin: never negative).
        warnings.filterwarnings("ignore", "Exporting aten::index operator", UserWarning)
        # The TorchScript exporter (dynamo=False), deprecated since torch 2.9 but still
        # supported: the shipped graphs are reproduced by it bit for bit from their
        # snapshot (tools/train_dancer.sh), which the runtime tests, int8 quantisation and
        # the model card's figures rest on. The torch.export-based one writes another
        # graph; moving to it means re-exporting and re-measuring the shipped dancer.
        warnings.filterwarnings(
            "ignore", "You are using the legacy TorchScript", DeprecationWarning
        )
        warnings.filterwarnings("ignore", "The feature will be removed", DeprecationWarning)
        torch.onnx.export(
            wrapped,
            args,
            str(tmp),
            input_names=names,
            output_names=["pred"],
            opset_version=17,
            dynamo=False,
            dynamic_axes=axes,
        )
    meta = metadata(cfg, norm, dict(extra or {}, precision="fp32"))
    _set_metadata(tmp, meta)
    tmp.replace(out)
    written = [out]
    if int8:
        from onnxruntime.quantization import QuantType, quantize_dynamic

        q = out.with_name(out.stem + ".int8.onnx")
        with tempfile.TemporaryDirectory() as td:
            tq = Path(td) / "q.onnx"
            root = logging.getLogger()
            level = root.level
            root.setLevel(logging.ERROR)  # it suggests a pre-processing step we do not need
            try:
                quantize_dynamic(str(out), str(tq), weight_type=QuantType.QInt8)
            finally:
                root.setLevel(level)
            _set_metadata(tq, dict(meta, extra=json.dumps(dict(extra or {}, precision="int8"))))
            tq.replace(q)
        written.append(q)
    return written


def import_onnx(path: str | Path) -> tuple[FactConfig, dict[str, torch.Tensor], dict]:
    """The inverse of `export_onnx` for an fp32 file: its config, the FACT state dict and
    the normalisation, so a shipped model can be fine-tuned (`train --init`). Weight
    matrices are found by the exporter's node scopes (/model/motion/blocks.0/attn/qkv/
    MatMul -> motion.blocks.0.attn.qkv.weight, transposed)."""
    import onnx
    from onnx import numpy_helper

    path = Path(path)
    try:
        proto = onnx.load(str(path))
    except Exception as exc:  # noqa: BLE001 - onnx raises DecodeError, OSError, ...
        raise InputError(f"{path}: not a readable ONNX model ({exc})") from None
    meta = {p.key: p.value for p in proto.metadata_props}
    info = read_metadata(meta, str(path))
    if info.extra.get("precision", "fp32") != "fp32":
        raise InputError(
            f"{path}: an {info.extra['precision']} model; fine-tune from the "
            "fp32 file (without .int8)"
        )
    inits = {i.name: numpy_helper.to_array(i) for i in proto.graph.initializer}
    want = FACT(info.config).state_dict()
    got: dict[str, torch.Tensor] = {}
    for name, arr in inits.items():  # biases, norms, positions keep their names
        key = name.removeprefix("model.")
        if name.startswith("model.") and key in want:
            got[key] = torch.from_numpy(arr.copy())
    for node in proto.graph.node:
        w = [x for x in node.input if x in inits]
        if node.op_type not in ("MatMul", "Gemm") or not w or not node.name.startswith("/model/"):
            continue
        parts: list[str] = []
        for seg in node.name.strip("/").split("/")[1:-1]:
            if parts and seg.startswith(parts[-1] + "."):  # Sequential children repeat it
                parts[-1] = seg
            else:
                parts.append(seg)
        key = ".".join(parts) + ".weight"
        arr = inits[w[0]]
        trans_b = any(a.name == "transB" and a.i for a in node.attribute)
        mat = arr if node.op_type == "Gemm" and trans_b else arr.T
        if key in want and tuple(want[key].shape) == mat.shape:
            got[key] = torch.from_numpy(np.ascontiguousarray(mat))
    missing = sorted(set(want) - set(got))
    if missing:
        raise InputError(
            f"{path}: cannot recover the weights {', '.join(missing[:4])}"
            f"{' ...' if len(missing) > 4 else ''} from the graph"
        )
    return info.config, got, info.norm
