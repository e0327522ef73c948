"""Fuzzing the model reader: a real exported model (the tiny FACT, ONNX) mutated at the
byte level (the protobuf) and in its metadata (each livedance key, and each field of its
config and normalization, given a wrong type, an out-of-range, huge or NaN value), read
by `livedance info` and, for the metadata mutants, played by `livedance render` for a
second of real music. Each case ends with exit 0 (finite motion) or a named error (exit
2/3/4 naming the model), in its time and memory bounds; none escapes with a traceback
or hangs."""

import json

import numpy as np
import onnx
import soundfile as sf
from fuzz import check, mutations, run_cases

VALUES = [None, -1, 0, 1, 240, 10**6, 1e308, "x", [], {}, [1, 2], True, 0.5, "nan"]


def meta_mutants(model: onnx.ModelProto, rng: np.random.Generator) -> list[onnx.ModelProto]:
    props = {p.key: p.value for p in model.metadata_props}
    variants: list[dict] = []
    for key in sorted(props):
        for v in rng.choice(len(VALUES), 2, replace=False):
            variants.append({**props, key: json.dumps(VALUES[int(v)])})
        variants.append({k: x for k, x in props.items() if k != key})  # missing
    cfg = json.loads(props["config"])
    for field in sorted(cfg):
        v = VALUES[int(rng.integers(0, len(VALUES)))]
        variants.append({**props, "config": json.dumps({**cfg, field: v})})
    for field in ("motion_frames", "audio_frames", "n_pred"):  # sizes a step allocates
        for v in (240, 10**6, 0):
            variants.append({**props, "config": json.dumps({**cfg, field: v})})
    norm = json.loads(props["normalization"])
    for field in sorted(norm):
        for bad in (
            [float("nan")] * len(norm[field]),
            norm[field][:-1],
            [1e300] * len(norm[field]),
        ):
            variants.append({**props, "normalization": json.dumps({**norm, field: bad})})
    variants.append({**props, "normalization": "[1,2]"})
    out = []
    for v in variants:
        m = onnx.ModelProto()
        m.CopyFrom(model)
        del m.metadata_props[:]
        for k, x in v.items():
            m.metadata_props.add(key=k, value=x)
        out.append(m)
    return out


def test_mutated_models_play_or_are_refused_by_name(tiny_model, shared_data, tmp_path):
    rng = np.random.default_rng(8)
    data = tiny_model.read_bytes()
    music = tmp_path / "music.wav"
    audio, sr = sf.read(shared_data / "music" / "Kevin_MacLeod_-_Vibe_Ace.ogg", frames=22050)
    sf.write(music, audio, sr)
    cases, names, outs = [], [], []
    for i, raw in enumerate([data, *mutations(data, rng, 30)]):
        f = tmp_path / f"b{i:03d}.onnx"
        f.write_bytes(raw)
        cases.append({"argv": ["info", str(f)]})
        names.append(f.name)
    for i, m in enumerate(meta_mutants(onnx.load(tiny_model), rng)):
        f = tmp_path / f"m{i:03d}.onnx"
        onnx.save(m, f)
        out = tmp_path / f"m{i:03d}.npz"
        cases.append({"argv": ["info", str(f)]})
        cases.append(
            {
                "argv": [
                    "render",
                    str(music),
                    "--model",
                    str(f),
                    "--out",
                    str(out),
                    "--duration",
                    "1",
                    "--step-latency",
                    "0",
                ]
            }
        )
        names += [f.name, f.name]
        outs.append(out)
    results = run_cases(cases, timeout_s=20, total_s=400)
    counts = check(results, cases, names)
    assert results[0]["rc"] == 0  # the real model reads
    assert results[0]["peak_mb"] < 2000
    played = 0
    for out in outs:
        if out.exists():
            with np.load(out) as z:
                for k in z.files:
                    if z[k].dtype.kind == "f":
                        assert np.isfinite(z[k]).all(), (out, k)
            played += 1
    assert counts.get(3, 0) > 20 and played > 5  # both outcomes reached
    print(f"model fuzz: {len(cases)} cases, exit codes {counts}, {played} rendered")
