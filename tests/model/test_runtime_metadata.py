"""A model file's livedance metadata is checked field by field: a damaged or crafted one is
refused with InputError (exit 3) naming the file and the field, before anything the
metadata sizes is allocated."""

import json

import numpy as np
import onnx
import pytest
from helpers import run_cli

from livedance.errors import InputError
from livedance.model.runtime import MAX_WINDOW_FRAMES, FactRuntime, read_metadata


def _meta(model) -> dict[str, str]:
    return {p.key: p.value for p in onnx.load(str(model)).metadata_props}


def _with_meta(model, tmp_path, **fields) -> str:
    proto = onnx.load(str(model))
    for p in proto.metadata_props:
        if p.key in fields:
            p.value = fields[p.key]
    out = tmp_path / "crafted.onnx"
    onnx.save(proto, str(out))
    return str(out)


def test_the_real_metadata_reads(tiny_model):
    info = read_metadata(_meta(tiny_model), "tiny.onnx")
    assert info.norm["motion_std"].shape == (219,)
    assert info.config.motion_frames == 30


def test_normalization_that_is_a_list_is_refused_by_run_and_info(tiny_model, tmp_path):
    crafted = _with_meta(tiny_model, tmp_path, normalization="[1,2]")
    with pytest.raises(InputError, match="crafted.onnx: metadata 'normalization' is a JSON list"):
        FactRuntime(crafted)
    for args in (["info", crafted], ["demo", "--no-window", "-q", "--duration", "1"]):
        proc = run_cli(*args, *([] if args[0] == "info" else ["--model", crafted]), check=False)
        assert proc.returncode == 3, proc.stderr[-800:]
        assert "crafted.onnx: metadata 'normalization'" in proc.stderr
        assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("field", "value", "why"),
    [
        ("normalization", "{not json", "'normalization' is not valid JSON"),
        ("normalization", "[" * 100_000 + "]" * 100_000, "'normalization' is not valid JSON"),
        ("normalization", '{"motion_mean": "x"}', "'motion_mean': expected a finite number"),
        ("normalization", '{"motion_mean": [[1]]}', "'motion_mean': expected a finite number"),
        ("normalization", '{"motion_mean": [1, 2]}', "'motion_mean': expected 219 numbers"),
        ("normalization", '{"audio_std": NaN}', "'audio_std': expected a finite number"),
        ("config", '"live"', "'config' is a JSON str, expected an object"),
        ("config", '{"hidden": "big"}', "metadata 'config': hidden: expected a positive"),
        ("config", '{"bogus": 1}', "metadata 'config': unknown key 'bogus'"),
        ("extra", "7", "'extra' is a JSON int, expected an object"),
    ],
)
def test_damaged_fields_name_the_field(tiny_model, field, value, why):
    meta = dict(_meta(tiny_model), **{field: value})
    with pytest.raises(InputError, match="^m.onnx: ") as exc:
        read_metadata(meta, "m.onnx")
    assert why in str(exc.value)
    assert len(str(exc.value)) < 400


def test_windows_are_bounded_before_anything_is_allocated(tiny_model, tmp_path):
    meta = _meta(tiny_model)
    config = json.loads(meta["config"])
    for key in ("motion_frames", "audio_frames"):
        huge = dict(config, **{key: 1_000_000})
        crafted = _with_meta(tiny_model, tmp_path, config=json.dumps(huge))
        with pytest.raises(InputError, match=f"{key} = 1000000: at most {MAX_WINDOW_FRAMES}"):
            FactRuntime(crafted)
    crafted = _with_meta(tiny_model, tmp_path, config=json.dumps(dict(config, motion_dim=300)))
    with pytest.raises(InputError, match="motion_dim = 300"):
        FactRuntime(crafted)
    # The real file still loads, and its norm is the numbers it holds.
    assert np.all(FactRuntime(tiny_model).info.norm["audio_std"] == 1.0)
