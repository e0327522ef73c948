"""Recover the shipped model's torch weights from livedance/data/default.onnx, prove the
recovery exact, and re-export it with the current FACT graph (the same weights and the
same metadata, byte for byte).

There is no torch checkpoint of the shipped dancer, only its ONNX files. The weights are
read back twice, independently: by `import_onnx` (the exporter's node scopes) and by
walking the graph's weight MatMuls in forward order against FACT's Linear layers by
shape (no names used); the two must agree bit for bit, and the normalisation in the
metadata must equal the graph's own constants. The proof is then behavioural: the
recovered FactIO, exported, must give the old file's outputs.

    python tools/reexport_default.py --old OLD_DIR --out OUT_DIR   # prove, write to OUT_DIR
    python tools/reexport_default.py --old OLD_DIR --out livedance/data   # ship

OLD_DIR holds the old default.onnx and default.int8.onnx (copy them away first: the
shipped ones are overwritten when OUT_DIR is livedance/data). Prints the max abs
differences as JSON; exits non-zero if fp32 differs by more than `--tol`.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import numpy_helper

from livedance.model.defaults import load_seed, seed_names
from livedance.model.export import export_onnx, import_onnx
from livedance.model.fact import FACT, FactIO, velocity_scale
from livedance.model.runtime import FactRuntime, read_metadata


def walk_weights(proto: onnx.ModelProto, model: FACT) -> dict[str, np.ndarray]:
    """The Linear weights by graph order alone: the k-th MatMul/Gemm with a weight
    initializer is the k-th nn.Linear of FACT in forward order (which is the module
    order: motion encoder, audio encoder, vigour, cross blocks, head)."""
    inits = {i.name: numpy_helper.to_array(i) for i in proto.graph.initializer}
    mats = []
    for node in proto.graph.node:  # the exporter writes nodes in execution order
        if node.op_type in ("MatMul", "Gemm"):
            w = [x for x in node.input[1:] if x in inits]
            if w:
                trans_b = any(a.name == "transB" and a.i for a in node.attribute)
                arr = inits[w[0]]
                mats.append(arr if node.op_type == "Gemm" and trans_b else arr.T)
    linears = [(n, m) for n, m in model.named_modules() if isinstance(m, torch.nn.Linear)]
    if len(mats) != len(linears):
        raise SystemExit(f"graph has {len(mats)} weight MatMuls, FACT {len(linears)} Linears")
    out = {}
    for (name, lin), mat in zip(linears, mats, strict=True):
        if tuple(lin.weight.shape) != mat.shape:
            raise SystemExit(f"{name}: FACT {tuple(lin.weight.shape)}, graph {mat.shape}")
        out[name + ".weight"] = np.ascontiguousarray(mat)
    return out


def recover(path: Path) -> tuple[FactIO, dict[str, np.ndarray], dict[str, str]]:
    """The old file's FactIO (eval), its normalisation and its metadata, every weight
    checked twice."""
    proto = onnx.load(str(path))
    meta = {p.key: p.value for p in proto.metadata_props}
    info = read_metadata(meta, str(path))
    cfg, state, norm = import_onnx(path)
    model = FACT(cfg).eval()
    model.load_state_dict(state, strict=True)  # every parameter, nothing extra
    walked = walk_weights(proto, model)
    for key, mat in walked.items():
        if not np.array_equal(state[key].numpy(), mat):
            raise SystemExit(f"{key}: the name scopes and the graph walk disagree")
    inits = {i.name: numpy_helper.to_array(i) for i in proto.graph.initializer}
    for key in (
        "motion_mean",
        "motion_std",
        "audio_mean",
        "audio_std",
        "vigour_mean",
        "vigour_std",
    ):
        if key in inits and not np.array_equal(inits[key], np.asarray(info.norm[key])):
            raise SystemExit(f"{key}: the metadata's normalisation is not the graph's")
    if "velocity_std" in norm:  # baked in as a Constant (velocity_scale), not an initializer
        consts = [
            numpy_helper.to_array(a.t)
            for n in proto.graph.node
            if n.op_type == "Constant"
            for a in n.attribute
            if a.type == onnx.AttributeProto.TENSOR and tuple(a.t.dims) == (cfg.motion_dim,)
        ]
        scale = velocity_scale(torch.as_tensor(norm["velocity_std"])).numpy()
        if not any(np.array_equal(c, scale) for c in consts):
            raise SystemExit("velocity_std: the metadata's is not the graph's velocity scale")
    return FactIO(model, norm).eval(), norm, meta


def inputs(io: FactIO, rng: np.random.Generator) -> list[tuple[str, dict[str, np.ndarray]]]:
    """Batches of 1 and 3: random raw motion (around the normalisation) and the real seed
    windows, random audio; every style, vigours from calm to wild."""
    cfg = io.model.cfg
    mean, std = io.motion_mean.numpy(), io.motion_std.numpy()
    seeds = np.stack([load_seed(n)[-cfg.motion_frames :] for n in seed_names()])
    cases = []
    for b in (1, 3):
        for kind in ("random", "seed"):
            for style in range(max(1, len(cfg.styles))):
                for vig in (-1.0, 0.0, 1.5, 3.0):
                    if kind == "random":
                        m = mean + std * rng.normal(size=(b, cfg.motion_frames, cfg.motion_dim))
                    else:
                        m = seeds[rng.choice(len(seeds), b, replace=False)]
                    feed = {
                        "motion": m.astype(np.float32),
                        "audio": rng.normal(size=(1, cfg.audio_frames, cfg.audio_dim)).astype(
                            np.float32
                        ),
                        "style": np.full(b, style, np.int64),
                        "vigour": (vig + 0.3 * rng.normal(size=b)).astype(np.float32),
                    }
                    cases.append((f"{kind} b{b} style{style} vigour{vig}", feed))
    return cases


def run(rt: FactRuntime, feed: dict[str, np.ndarray], audio_batch_1: bool) -> np.ndarray:
    """One step; the audio (1, ...) given as is where the graph takes it, else repeated."""
    b = len(feed["motion"])
    a = feed["audio"] if audio_batch_1 else np.repeat(feed["audio"], b, axis=0)
    names = {i.name for i in rt.session.get_inputs()}
    f = {k: v for k, v in dict(feed, audio=a).items() if k in names}
    return rt.session.run(["pred"], f)[0]


def audio_separate(rt: FactRuntime) -> bool:
    shapes = {i.name: i.shape for i in rt.session.get_inputs()}
    return shapes["audio"][0] != shapes["motion"][0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--tol", type=float, default=1e-4)
    args = ap.parse_args()
    old_fp32, old_int8 = args.old / "default.onnx", args.old / "default.int8.onnx"
    io, norm, meta = recover(old_fp32)
    meta_int8 = {p.key: p.value for p in onnx.load(str(old_int8)).metadata_props}
    extra = json.loads(meta["extra"])
    extra.pop("precision", None)  # export_onnx adds it per file
    tmp = Path(tempfile.mkdtemp(prefix="reexport-"))  # nothing half-written in --out
    fp32, int8 = export_onnx(io.model, norm, tmp / "default.onnx", int8=True, extra=extra)
    # The metadata copied exactly. The export's own differs in the config alone: the old
    # file's names options since removed, at the values the model now has.
    same_meta = [
        {p.key: p.value for p in onnx.load(str(path)).metadata_props} == want
        for path, want in ((fp32, meta), (int8, meta_int8))
    ]
    for path, want in ((fp32, meta), (int8, meta_int8)):
        proto = onnx.load(str(path))
        del proto.metadata_props[:]
        for k, v in want.items():
            e = proto.metadata_props.add()
            e.key, e.value = k, v
        onnx.save(proto, str(path))
    rts = {
        name: FactRuntime(p)
        for name, p in (("old", old_fp32), ("old8", old_int8), ("new", fp32), ("new8", int8))
    }
    sep = audio_separate(rts["new"])
    rng = np.random.default_rng(0)
    diffs: dict[str, float] = {k: 0.0 for k in ("torch", "fp32", "fp32_b", "int8", "int8_b")}
    spread_err = {"old8_mean": 0.0, "old8_max": 0.0, "new8_mean": 0.0, "new8_max": 0.0}
    for _, feed in inputs(io, rng):
        b = len(feed["motion"])
        with torch.no_grad():
            ref = io(
                torch.from_numpy(feed["motion"]),
                torch.from_numpy(np.repeat(feed["audio"], b, axis=0)),
                torch.from_numpy(feed["style"]),
                torch.from_numpy(feed["vigour"]),
            ).numpy()
        old = run(rts["old"], feed, False)
        old8 = run(rts["old8"], feed, False)
        new = run(rts["new"], feed, sep)
        new8 = run(rts["new8"], feed, sep)
        diffs["torch"] = max(diffs["torch"], float(np.abs(ref - old).max()))
        diffs["fp32"] = max(diffs["fp32"], float(np.abs(new - old).max()))
        diffs["int8"] = max(diffs["int8"], float(np.abs(new8 - old8).max()))
        # ... and the old callers' way (audio repeated to the motion batch).
        diffs["fp32_b"] = max(
            diffs["fp32_b"], float(np.abs(run(rts["new"], feed, False) - old).max())
        )
        diffs["int8_b"] = max(
            diffs["int8_b"], float(np.abs(run(rts["new8"], feed, False) - old8).max())
        )
        s = float(old.std())  # the documented int8 tolerance: relative to the spread
        for name, q in (("old8", old8), ("new8", new8)):
            e = np.abs(q - old)
            spread_err[name + "_mean"] = max(spread_err[name + "_mean"], float(e.mean()) / s)
            spread_err[name + "_max"] = max(spread_err[name + "_max"], float(e.max()) / s)
    report = {
        "max_abs": diffs,
        "int8_err_over_std": spread_err,
        "audio_batch_axis_separate": sep,
        "export_metadata_identical": same_meta,
    }
    print(json.dumps(report, indent=1))
    if diffs["torch"] > args.tol or diffs["fp32"] > args.tol or diffs["fp32_b"] > args.tol:
        print("fp32 outputs differ: not written", file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    shutil.move(fp32, args.out / "default.onnx")
    shutil.move(int8, args.out / "default.int8.onnx")
    shutil.rmtree(tmp)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
