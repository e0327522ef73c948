"""The seeds a show starts from fit the model's motion window: a model whose window is
longer than the shipped 120-frame seeds plays (the seed's first pose held before it)
instead of crashing in onnxruntime; an unknown seed name is a config error (exit 4)."""

import dataclasses

import numpy as np
import pytest
import soundfile as sf
import torch
from helpers import run_cli

from livedance.audio.demo import DemoTrack
from livedance.config import Config, apply_overrides
from livedance.errors import ConfigError, InputError
from livedance.model.config import load_model_config
from livedance.model.defaults import fit_seed, load_seed
from livedance.model.export import export_onnx, identity_norm
from livedance.model.fact import FACT
from livedance.motion.npzfile import load_npz
from livedance.show.harness import open_engine


@pytest.fixture(scope="module")
def long_window_model(tmp_path_factory):
    torch.manual_seed(0)
    cfg = dataclasses.replace(load_model_config("tiny"), motion_frames=240)
    out = tmp_path_factory.mktemp("m240") / "m240.onnx"
    return export_onnx(FACT(cfg).eval(), identity_norm(cfg), out)[0]


def test_fit_seed_holds_the_first_pose_and_refuses_what_is_not_motion():
    seed = load_seed()
    assert len(seed) == 120
    same, held = fit_seed(seed, 120, "seed")
    assert same is seed and not held
    longer, held = fit_seed(seed, 240, "seed")
    assert held and longer.shape == (240, 219)
    assert np.array_equal(longer[120:], seed) and np.all(longer[:120] == seed[0])
    with pytest.raises(InputError, match="s.npz: expected \\(frames, 219\\)"):
        fit_seed(np.zeros((10, 7), np.float32), 120, "s.npz")
    with pytest.raises(InputError, match="s.npz: expected"):
        fit_seed(np.zeros((0, 219), np.float32), 120, "s.npz")
    bad = seed.copy()
    bad[3, 5] = np.nan
    with pytest.raises(InputError, match="s.npz: holds NaN"):
        fit_seed(bad, 120, "s.npz")


def test_a_model_with_a_longer_window_than_the_seeds_plays(long_window_model, tmp_path):
    eng, osc = open_engine(Config(), "demo", str(long_window_model), [], realtime=False)
    try:
        assert all(len(s) >= 240 for s in eng.seeds.values())
    finally:
        osc.close()
        eng.source.stop()
    music = tmp_path / "m.wav"
    sf.write(music, DemoTrack("disco", seed=0, bpm=120).render(3.0)[0], 48000)
    for extra in ([], ["--paper-loop"]):
        out = tmp_path / "out.npz"
        proc = run_cli(
            "render", music, "--model", long_window_model, "--out", out, "--duration", "1",
            "--step-latency", "30", *extra, check=False, timeout=120,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-800:]
        assert "first pose held" in proc.stderr
        motion = load_npz(out)
        assert len(motion) == 60 and np.isfinite(motion.rotations).all()


def test_an_unknown_seed_name_is_a_config_error(tiny_model):
    cfg = apply_overrides(Config(), ['model.seed_motion="nosuch"'])
    with pytest.raises(ConfigError, match="seed_motion 'nosuch': no such seed"):
        open_engine(cfg, "demo", str(tiny_model), [], realtime=False)
    proc = run_cli(
        "demo", "--no-window", "-q", "--duration", "1", "--model", tiny_model,
        "--set", 'model.seed_motion="nosuch"', check=False, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 4 and "no such seed" in proc.stderr, proc.stderr[-500:]
