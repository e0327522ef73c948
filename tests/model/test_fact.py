import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from livedance.errors import ConfigError, InputError, LivedanceError
from livedance.model.config import FactConfig, load_model_config, preset_names
from livedance.model.export import export_onnx
from livedance.model.fact import FACT, FactIO
from livedance.model.runtime import FactRuntime
from livedance.model.window import audio_window

RNG = np.random.default_rng(0)


def random_norm(cfg):
    return {
        "motion_mean": RNG.normal(size=cfg.motion_dim).astype(np.float32),
        "motion_std": RNG.uniform(0.5, 2, cfg.motion_dim).astype(np.float32),
        "audio_mean": RNG.normal(size=cfg.audio_dim).astype(np.float32),
        "audio_std": RNG.uniform(0.5, 2, cfg.audio_dim).astype(np.float32),
    }


def test_presets_and_paper_size():
    assert {"paper", "live", "dancer", "tiny"} <= set(preset_names())
    paper = load_model_config("paper")
    assert (
        paper.hidden,
        paper.heads,
        paper.audio_layers,
        paper.motion_layers,
        paper.cross_layers,
        paper.ff,
    ) == (800, 10, 2, 2, 12, 3072)
    assert paper.attention_scale == "hidden" and paper.alignment == "paper"
    live = load_model_config("live")
    assert live.alignment == "causal"
    # The preset called "dancer" is the shipped model's architecture (its training data
    # adds the styles).
    from livedance.model.defaults import default_model_path
    from livedance.model.runtime import FactRuntime

    shipped = FactRuntime(default_model_path(), check=False).config.to_dict()
    keys = (
        "hidden",
        "heads",
        "audio_layers",
        "motion_layers",
        "cross_layers",
        "ff",
        "motion_frames",
        "audio_frames",
        "n_pred",
        "frames_per_token",
        "alignment",
        "attention_scale",
        "fps",
        "relative",
        "absolute_root",
        "absolute_pose",
        "hypotheses",
    )
    dancer = load_model_config("dancer")
    assert {k: shipped[k] for k in keys} == {k: dancer.to_dict()[k] for k in keys}
    assert shipped["pull"] == 0.3 and dancer.pull == 0.0  # (exported with --pull 0.3)
    n = FACT(paper).num_params()
    assert 115e6 < n < 125e6  # "about 120 M parameters"


def test_forward_shapes_and_attention_scale_option():
    torch.manual_seed(0)
    cfg = load_model_config("tiny")
    m = FACT(cfg).eval()
    x = torch.randn(2, cfg.motion_frames, 219)
    a = torch.randn(2, cfg.audio_frames, 35)
    y = m(x, a)
    assert y.shape == (2, cfg.n_pred, 219)
    other = FACT(FactConfig.from_dict(dict(cfg.to_dict(), attention_scale="hidden"))).eval()
    other.load_state_dict(m.state_dict())
    assert not torch.allclose(other(x, a), y)  # the scale changes the attention
    # Full attention: the last audio frame influences the first predicted frame.
    a2 = a.clone()
    a2[:, -1] += 5.0
    assert not torch.allclose(m(x, a2)[:, 0], y[:, 0])


def test_the_head_reads_the_oldest_motion_positions():
    """With no attention between tokens, each output position is its own frame's: the
    paper's head (the first n_pred output positions) hears only the oldest frames."""
    torch.manual_seed(0)
    base = dict(load_model_config("tiny").to_dict(), motion_layers=0, cross_layers=0)
    x = torch.randn(1, base["motion_frames"], 219)
    a = torch.randn(1, base["audio_frames"], 35)
    old, new = x.clone(), x.clone()
    old[:, 0] += 5.0  # the oldest frame
    new[:, -1] += 5.0  # the newest
    m = FACT(FactConfig.from_dict(base)).eval()
    with torch.no_grad():
        y = m(x, a)
        assert not torch.allclose(m(old, a), y)
        assert torch.equal(m(new, a), y)


def test_removed_experiment_options_load_at_their_value_and_are_refused_otherwise():
    """Model files and runs from before the residual/anchor/head_from/canonical options
    were removed carry them at the values the model now has: those load; a model that
    used one is refused by name, not played wrongly."""
    base = load_model_config("tiny").to_dict()
    old = dict(
        base, canonical=False, residual=False, head_from="first", anchor=False, anchor_root=True
    )
    assert FactConfig.from_dict(old) == FactConfig.from_dict(base)
    for key, value in (
        ("residual", True),
        ("canonical", True),
        ("head_from", "last"),
        ("anchor", True),
        ("anchor_root", False),
    ):
        with pytest.raises(ConfigError, match=f"{key} = .*no longer plays"):
            FactConfig.from_dict(dict(base, **{key: value}), "old.onnx")


def test_bad_model_configs(tmp_path):
    with pytest.raises(ConfigError, match="heads: 3 does not divide hidden = 32"):
        FactConfig.from_dict(dict(load_model_config("tiny").to_dict(), heads=3))
    f = tmp_path / "m.toml"
    f.write_text("[model]\nhiden = 5\n")
    with pytest.raises(ConfigError, match="m.toml: unknown key 'hiden'"):
        load_model_config(f)
    with pytest.raises(ConfigError, match="presets: dancer, live, paper, tiny"):
        load_model_config("huge")


def test_alignment_windows():
    cfg = FactConfig(motion_frames=4, audio_frames=6, n_pred=2)
    feats = np.arange(100, dtype=np.float32)[:, None]
    causal = audio_window(feats, 50, cfg, "causal")[:, 0]
    assert np.array_equal(causal, np.arange(45, 51))  # ends at the current frame
    paper = audio_window(feats, 50, cfg, "paper")[:, 0]
    assert np.array_equal(paper, np.arange(48, 54))  # (t+1)-3 .. (t+1)+2: future audio
    edge = audio_window(feats, 1, cfg, "causal")[:, 0]
    assert np.array_equal(edge, [0, 0, 0, 0, 0, 1])  # padded with the first frame


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    torch.manual_seed(1)
    cfg = load_model_config("live")
    model = FACT(cfg).eval()
    norm = random_norm(cfg)
    paths = export_onnx(model, norm, tmp_path_factory.mktemp("m") / "live.onnx", int8=True)
    return model, norm, paths


def test_onnxruntime_equals_torch_fp32_and_int8_tolerance(exported):
    model, norm, (fp32, int8) = exported
    cfg = model.cfg
    x = RNG.normal(size=(3, cfg.motion_frames, 219)).astype(np.float32)
    a = RNG.normal(size=(3, cfg.audio_frames, 35)).astype(np.float32)
    with torch.no_grad():
        ref = FactIO(model, norm)(torch.from_numpy(x), torch.from_numpy(a)).numpy()
    out = FactRuntime(fp32).predict(x, a)
    assert out.shape == ref.shape
    assert np.abs(out - ref).max() <= 1e-4
    # Documented int8 tolerance (docs/model.md): error within 5% of the output's spread.
    q = FactRuntime(int8).predict(x, a)
    spread = ref.std()
    assert np.abs(q - ref).mean() <= 0.02 * spread and np.abs(q - ref).max() <= 0.1 * spread
    assert int8.stat().st_size < 0.5 * fp32.stat().st_size


def test_runtime_needs_no_torch_and_reads_metadata(exported):
    _, _, (fp32, _) = exported
    code = (
        "import sys, numpy as np\n"
        "from livedance.model.runtime import FactRuntime\n"
        f"rt = FactRuntime({str(fp32)!r})\n"
        "c = rt.config\n"
        "y = rt.predict(np.zeros((c.motion_frames, 219), np.float32),"
        " np.zeros((c.audio_frames, 35), np.float32))\n"
        "import json; print(json.dumps({'torch': 'torch' in sys.modules, 'shape': y.shape,"
        " 'alignment': c.alignment, 'fps': c.fps}))\n"
    )
    out = json.loads(
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
    )
    assert out == {"torch": False, "shape": [20, 219], "alignment": "causal", "fps": 60}


def test_runtime_errors(exported, tmp_path):
    _, _, (fp32, _) = exported
    with pytest.raises(LivedanceError, match="'tpu': expected auto or one of cpu, cuda"):
        FactRuntime(fp32, provider="tpu")
    with pytest.raises(LivedanceError, match="not in this onnxruntime build; available"):
        FactRuntime(fp32, provider="cuda")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"\x08\x01garbage")
    with pytest.raises(InputError, match="bad.onnx: not a loadable ONNX model"):
        FactRuntime(bad)
    with pytest.raises(InputError, match="no such model file"):
        FactRuntime(tmp_path / "none.onnx")
    rt = FactRuntime(fp32)
    with pytest.raises(InputError, match="at 60 fps; the engine makes 35-dim at 30 fps"):
        rt.check_features(30)


def test_provider_auto_takes_a_gpu_where_there_is_one_else_the_cpu_and_says_so(exported):
    from livedance.model.runtime import choose_provider

    assert choose_provider("auto", ["CUDAExecutionProvider", "CPUExecutionProvider"])[0] == "cuda"
    name, note = choose_provider("auto", ["CPUExecutionProvider"])
    assert name == "cpu" and "no GPU execution provider" in note
    assert choose_provider("cpu", ["CUDAExecutionProvider"]) == ("cpu", None)
    # This machine has no GPU: auto runs on the CPU, with the note for the user.
    _, _, (fp32, _) = exported
    rt = FactRuntime(fp32, provider="auto")
    assert rt.provider == "cpu" and "CPU" in rt.provider_note
