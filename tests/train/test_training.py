import json
import pickle
import shutil
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from livedance.audio.demo import DemoTrack
from livedance.errors import InputError
from livedance.model.config import load_model_config
from livedance.motion.files import load_motion
from livedance.motion.npzfile import save_npz
from livedance.train.data import WindowSampler, load_pairs
from livedance.train.loop import TrainOptions, load_checkpoint, normalization, train


@pytest.fixture(scope="module")
def pairs_dir(tmp_path_factory, cmu_bvh_files):
    d = tmp_path_factory.mktemp("pairs")
    for i, f in enumerate(cmu_bvh_files[1:4]):
        m = load_motion(f).slice(0, 240)
        save_npz(m, d / f"{f.stem}.npz")
        audio, _ = DemoTrack("house", seed=i, bpm=120).render(m.duration + 0.2)
        sf.write(d / f"{f.stem}.wav", audio, 48000)
    (d / "splits").mkdir()
    (d / "splits" / "val.txt").write_text(cmu_bvh_files[3].stem + "\n")
    return d


def opts(**kw):
    base = dict(
        steps=60,
        batch_size=8,
        lr=2e-3,
        warmup=10,
        val_every=20,
        ckpt_every=20,
        log_every=10,
        seed=3,
        noise=0.0,  # (the tests train plainly unless they say: teacher forcing, no noise)
        rollout=0,
        velocity_weight=0.0,
    )
    base.update(kw)
    return TrainOptions(**base)


@pytest.fixture(scope="module")
def base_run(pairs_dir, tmp_path_factory):
    """One plain 20-step run of the tiny config: (its folder, train's result). The tests
    that fine-tune from a trained model start from it (copied: theirs to change); it is
    what each of them trained first (seeded runs repeat: test_seeded_runs_repeat)."""
    run = tmp_path_factory.mktemp("base") / "a"
    return run, train(pairs_dir, load_model_config("tiny"), run, opts(steps=20), quiet=True)


def _base(base_run, tmp_path):
    """The base run copied to tmp_path / "a"."""
    shutil.copytree(base_run[0], tmp_path / "a")
    return tmp_path / "a"


def test_pairs_windows_and_normalization(pairs_dir, tmp_path):
    cfg = load_model_config("tiny")
    train_pairs, val_pairs = load_pairs(pairs_dir, cfg, cache=tmp_path / "cache")
    assert len(train_pairs) == 2 and len(val_pairs) == 1
    p = train_pairs[0]
    assert p.motion.shape[1] == 219 and p.features.shape[1] == 35
    assert len(p.motion) == len(p.features)
    assert list((tmp_path / "cache").glob("*.npy"))  # features cached per audio file
    sampler = WindowSampler(train_pairs, cfg, seed=0, max_rollout=2, stride=5)
    m, a, st = sampler.batch(16)
    assert m.shape == (16, cfg.motion_frames + cfg.n_pred, 219)
    assert a.shape == (16, 1, cfg.audio_frames, 35) and st.shape == (16,)
    # A clip for two self-fed steps of 5 frames: longer motion, one music window per step.
    m, a, _ = sampler.batch(4, rollout=2)
    assert m.shape == (4, cfg.motion_frames + 10 + cfg.n_pred, 219)
    assert a.shape == (4, 3, cfg.audio_frames, 35)
    norm = normalization(sampler, cfg, n=200)
    z = (m.reshape(-1, 219) - norm["motion_mean"]) / norm["motion_std"]
    assert abs(float(z.mean())) < 0.5 and norm["motion_std"].min() >= 1e-3


def test_style_folders_label_pairs_and_condition_the_model(pairs_dir, tmp_path):
    data = tmp_path / "styled"
    for style in ("modern", "salsa"):
        shutil.copytree(pairs_dir, data / style)
    cfg = load_model_config("tiny")
    train_pairs, val_pairs = load_pairs(data, cfg)
    assert {p.style for p in train_pairs} == {"modern", "salsa"}
    run = tmp_path / "run"
    train(
        data,
        cfg,
        run,
        opts(steps=20, rollout=2, rollout_stride=5, noise=0.1, velocity_weight=1.0),
        quiet=True,
    )
    ck = load_checkpoint(run)
    assert ck["config"]["styles"] == ["modern", "salsa"]
    from livedance.model.export import export_onnx
    from livedance.model.runtime import FactRuntime
    from livedance.train.loop import model_from_checkpoint

    path = export_onnx(model_from_checkpoint(ck), ck["norm"], tmp_path / "m.onnx")[0]
    rt = FactRuntime(path)
    assert rt.styles == ["modern", "salsa"] and rt.style == "modern"
    x = train_pairs[0].motion[: cfg.motion_frames]
    music = train_pairs[0].features[: cfg.audio_frames]
    a = rt.predict(x, music)
    rt.set_style("salsa")
    b = rt.predict(x, music)
    assert rt.style == "salsa" and not np.allclose(a, b)
    with pytest.raises(InputError, match="style 'tango'"):
        rt.set_style("tango")


def test_training_learns_checkpoints_and_resumes(pairs_dir, tmp_path):
    cfg = load_model_config("tiny")
    run = tmp_path / "run"
    res = train(
        pairs_dir, cfg, run, opts(steps=120, rollout=1, noise=0.05, velocity_weight=0.5), quiet=True
    )
    hist = res["history"]
    assert res["steps"] == 120 and hist[-1]["loss"] < hist[0]["loss"] * 0.8
    for f in ("checkpoint.pt", "best.pt", "config.toml", "norm.npz", "log.jsonl"):
        assert (run / f).exists(), f
    assert load_checkpoint(run)["step"] == 120
    with pytest.raises(InputError, match="already holds a run"):
        train(pairs_dir, cfg, run, opts(), quiet=True)
    more = train(pairs_dir, cfg, run, opts(steps=160, resume=True), quiet=True)
    assert more["steps"] == 160 and more["history"][0]["step"] > 120
    log = [json.loads(ln) for ln in (run / "log.jsonl").read_text().splitlines()]
    assert log[-1]["step"] == 160 and "steps_per_s" in log[-1]


def test_fine_tune_from_an_exported_model_starts_where_it_left_off(pairs_dir, base_run, tmp_path):
    from livedance.model.export import export_onnx, import_onnx
    from livedance.model.fact import FACT, FactIO
    from livedance.model.runtime import FactRuntime
    from livedance.train.loop import model_from_checkpoint

    cfg = load_model_config("tiny")
    ck = load_checkpoint(_base(base_run, tmp_path))
    fp32, int8 = export_onnx(model_from_checkpoint(ck), ck["norm"], tmp_path / "m.onnx", int8=True)
    # The exported graph gives back the weights: same config, same predictions.
    got_cfg, sd, norm = import_onnx(fp32)
    assert got_cfg == model_from_checkpoint(ck).cfg
    model = FACT(got_cfg)
    model.load_state_dict(sd)
    pair = load_pairs(pairs_dir, cfg)[0][0]
    x, music = pair.motion[: cfg.motion_frames], pair.features[: cfg.audio_frames]
    import torch

    with torch.no_grad():
        ours = FactIO(model.eval(), norm)(torch.from_numpy(x)[None], torch.from_numpy(music)[None])[
            0
        ].numpy()
    np.testing.assert_allclose(ours, FactRuntime(fp32).predict(x, music), atol=1e-4)
    with pytest.raises(InputError, match="int8 model"):
        import_onnx(int8)
    # Fine-tuning normalises by its own data (as a fresh run does) and learns on from the
    # model's weights: the first validation is the exported model's, not a fresh one's.
    fresh = train(pairs_dir, cfg, tmp_path / "fresh", opts(steps=10, val_every=10), quiet=True)
    tuned = train(
        pairs_dir, None, tmp_path / "ft", opts(steps=10, val_every=10, init=str(fp32)), quiet=True
    )
    ft = load_checkpoint(tmp_path / "ft")
    own = load_checkpoint(tmp_path / "fresh")["norm"]["motion_std"]
    np.testing.assert_allclose(ft["norm"]["motion_std"], own, rtol=1e-6)
    assert tuned["best_val"] < fresh["best_val"]


def test_a_fine_tune_re_expresses_the_model_in_its_data_normalisation(pairs_dir):
    """New data normalised its own way: the renormalised model computes what the init
    model did, and a dimension the old data held still loses its input weights."""
    import torch

    from livedance.model.fact import FACT, FactIO
    from livedance.train.loop import RENORM_MAX, _renormalised

    cfg = load_model_config("tiny")
    torch.manual_seed(0)
    model = FACT(cfg).eval()
    pairs = load_pairs(pairs_dir, cfg)[0]
    old = normalization(WindowSampler(pairs, cfg, seed=1), cfg)
    rng = np.random.default_rng(0)
    new = dict(old)
    for key in ("motion", "audio"):
        d = old[f"{key}_std"].shape[0]
        new[f"{key}_std"] = (old[f"{key}_std"] * rng.uniform(0.5, 2.0, d)).astype(np.float32)
        new[f"{key}_mean"] = (old[f"{key}_mean"] + old[f"{key}_std"] * rng.normal(0, 1, d)).astype(
            np.float32
        )
    still = 7  # a dimension the old data barely moved spreads widely in the new
    new["motion_std"][still] = old["motion_std"][still] * 2 * RENORM_MAX
    m2 = FACT(cfg).eval()
    m2.load_state_dict(_renormalised(model.state_dict(), cfg, old, new))
    m, a, _ = WindowSampler(pairs, cfg, seed=2).batch(4)
    x = torch.from_numpy(m[:, : cfg.motion_frames]).clone()
    x[..., still] = float(old["motion_mean"][still])  # held still, as the old data had it
    music = torch.from_numpy(a[:, 0])
    with torch.no_grad():
        before = FactIO(model, old)(x, music)
        after = FactIO(m2, new)(x, music)
        np.testing.assert_allclose(after.numpy(), before.numpy(), atol=2e-4)
        x[..., still] += 5 * float(new["motion_std"][still])
        np.testing.assert_allclose(FactIO(m2, new)(x, music).numpy(), after.numpy(), atol=1e-5)
        # ... where the plain model reads the same move as a huge input
        assert float((FactIO(model, old)(x, music) - before).abs().max()) > 1e-2


def test_a_vigour_input_is_trained_exported_and_asked_for_live(pairs_dir, base_run, tmp_path):
    """`--vigour` on a fine-tune adds the input (without effect at first), with the
    training windows' spread of motion in the normalisation; the exported model takes it
    and the runtime's vigour changes the prediction; a model without it ignores it."""
    import torch

    from livedance.model.export import export_onnx
    from livedance.model.fact import FactIO
    from livedance.model.runtime import FactRuntime
    from livedance.train.loop import model_from_checkpoint

    cfg = load_model_config("tiny")
    ck = load_checkpoint(_base(base_run, tmp_path))
    plain = export_onnx(model_from_checkpoint(ck), ck["norm"], tmp_path / "plain.onnx")[0]
    train(
        pairs_dir,
        None,
        tmp_path / "v",
        opts(steps=40, init=str(tmp_path / "a" / "checkpoint.pt"), vigour=True, rollout=1),
        quiet=True,
    )
    ck = load_checkpoint(tmp_path / "v")
    assert ck["config"]["vigour"] and float(ck["norm"]["vigour_std"]) > 0
    model = model_from_checkpoint(ck)
    # The real continuations' vigour is about a standard score over training windows.
    sampler = WindowSampler(load_pairs(pairs_dir, cfg)[0], cfg, seed=1)
    m = torch.from_numpy(sampler.batch(64)[0])
    z = FactIO(model, ck["norm"]).vigour_of(m[:, cfg.motion_frames - 1 :])
    assert abs(float(z.mean())) < 1.0 and 0.3 < float(z.std()) < 3.0
    path = export_onnx(model, ck["norm"], tmp_path / "v.onnx", int8=True)[1]
    rt = FactRuntime(path)
    x, music = m[0, : cfg.motion_frames].numpy(), sampler.batch(1)[1][0, 0]
    assert rt.vigour == 0.0
    a = rt.predict(x, music)
    rt.set_vigour(2.0)
    assert rt.vigour == 2.0 and not np.allclose(a, rt.predict(x, music))
    old = FactRuntime(plain)
    old.set_vigour(2.0)  # no such input: ignored
    assert old.vigour is None and old.predict(x, music).shape == a.shape


def test_hypotheses_split_from_a_one_future_model_and_the_vigour_picks_one(
    pairs_dir, base_run, tmp_path
):
    """`--hypotheses 3` on a fine-tune copies the one-future head three times (each starts
    as the old dance); winner-takes-all pulls them apart; the exported graph returns the
    hypothesis whose vigour is nearest the one asked for, so the runtime's vigour chooses
    between futures the model learnt."""
    import torch

    from livedance.model.export import export_onnx
    from livedance.model.fact import FactIO
    from livedance.model.runtime import FactRuntime
    from livedance.train.loop import model_from_checkpoint

    cfg = load_model_config("tiny")
    one = model_from_checkpoint(load_checkpoint(_base(base_run, tmp_path)))
    init = str(tmp_path / "a" / "checkpoint.pt")
    train(
        pairs_dir,
        None,
        tmp_path / "h0",
        opts(steps=1, lr=1e-9, init=init, hypotheses=3),
        quiet=True,
    )
    x, music, _ = _predictor(pairs_dir, cfg, tmp_path)  # (its windows; the outputs differ)

    def hyps(run):
        ck = load_checkpoint(tmp_path / run)
        io = FactIO(model_from_checkpoint(ck).eval(), ck["norm"])
        with torch.no_grad():
            mi, ai = io.inputs(x, music)
            return io, io.outputs(io.model(mi, ai))

    io, start = hyps("h0")
    assert start.shape == (4, 3, cfg.n_pred, 219)
    # each copy starts as the one-future model's prediction (up to the split noise)
    with torch.no_grad():
        mi, ai = io.inputs(x, music)
        ref = io.outputs(one.eval()(mi, ai))
    for h in range(3):
        assert float((start[:, h] - ref).abs().max()) < 0.05
    train(pairs_dir, None, tmp_path / "h", opts(steps=40, init=init, hypotheses=3), quiet=True)
    io, after = hyps("h")
    spread = float((after - after.mean(dim=1, keepdim=True)).abs().mean())
    assert spread > 5 * float((start - start.mean(dim=1, keepdim=True)).abs().mean())
    ck = load_checkpoint(tmp_path / "h")
    path = export_onnx(model_from_checkpoint(ck), ck["norm"], tmp_path / "h.onnx", int8=True)[0]
    rt = FactRuntime(path)
    xs, ms = x[0].numpy(), music[0].numpy()
    joined = torch.cat([x[:1, None, -1:].expand(1, 3, 1, 219), after[:1]], dim=2)[0]
    z = io.vigour_of(joined).numpy()
    for want in (float(z.min()) - 1, float(z.max()) + 1):
        rt.set_vigour(want)
        pick = int(np.argmin(np.abs(z - want)))
        np.testing.assert_allclose(rt.predict(xs, ms), after[0, pick].numpy(), atol=1e-3)
    assert int(np.argmin(z)) != int(np.argmax(z))
    # an untrained one (bench dancer's baseline row) exports with identity units
    from livedance.model.export import identity_norm
    from livedance.model.fact import FACT

    raw = FACT(model_from_checkpoint(ck).cfg).eval()
    path = export_onnx(raw, identity_norm(raw.cfg), tmp_path / "raw.onnx")[0]
    assert FactRuntime(path).predict(xs, ms).shape == (cfg.n_pred, 219)


def _predictor(pairs_dir, cfg, root):
    """Four training windows (motion, music) and a function: run name -> (checkpoint, its
    predictions for them)."""
    import torch

    from livedance.model.fact import FactIO
    from livedance.train.loop import model_from_checkpoint

    sampler = WindowSampler(load_pairs(pairs_dir, cfg)[0], cfg, seed=1)
    m, a, _ = (torch.from_numpy(v) for v in sampler.batch(4))
    x, music = m[:, : cfg.motion_frames], a[:, 0]

    def predict(run):
        ck = load_checkpoint(root / run)
        io = FactIO(model_from_checkpoint(ck).eval(), ck["norm"])
        with torch.no_grad():
            return ck, io(x, music)

    return x, music, predict


def _exports_as(ck, torch_pred, x, music, path):
    """Export the checkpoint; its graph predicts what torch did (first window)."""
    from livedance.model.export import export_onnx
    from livedance.model.runtime import FactRuntime
    from livedance.train.loop import model_from_checkpoint

    path = export_onnx(model_from_checkpoint(ck), ck["norm"], path)[0]
    np.testing.assert_allclose(
        FactRuntime(path).predict(x[0].numpy(), music[0].numpy()), torch_pred[0].numpy(), atol=1e-3
    )
    return path


def test_an_adapter_fine_tune_trains_one_style_and_keeps_the_old_dance(pairs_dir, tmp_path):
    """`--train-only style.salsa` from a model without styles: only the salsa row of the
    new style embedding learns; every other weight, the vigour scale that picks among the
    hypotheses, and so the dance in the first style, are the init model's."""
    import torch

    cfg = load_model_config("tiny")
    train(pairs_dir, cfg, tmp_path / "a", opts(steps=20, hypotheses=2), quiet=True)
    init = load_checkpoint(tmp_path / "a")
    data = tmp_path / "styled"
    for style in ("modern", "salsa"):
        shutil.copytree(pairs_dir, data / style)
    only = ("style.salsa",)
    path = str(tmp_path / "a" / "checkpoint.pt")
    train(data, None, tmp_path / "s", opts(steps=20, init=path, train_only=only), quiet=True)
    ck = load_checkpoint(tmp_path / "s")
    assert ck["config"]["styles"] == ["modern", "salsa"]
    rows = ck["model"]["style.weight"]
    assert float(rows[0].abs().max()) == 0.0 and float(rows[1].abs().mean()) > 1e-3
    for k in ("cross.0.mlp.0.weight", "motion.blocks.0.attn.qkv.weight", "audio.pos"):
        torch.testing.assert_close(ck["model"][k], init["model"][k], atol=0, rtol=0)
    for k in ("velocity_std", "vigour_mean", "vigour_std"):
        np.testing.assert_array_equal(ck["norm"][k], init["norm"][k])
    x, music, predict = _predictor(pairs_dir, cfg, tmp_path)
    _, ref = predict("a")
    _, modern = predict("s")  # (no style given: the first, modern)
    torch.testing.assert_close(modern, ref, atol=1e-4, rtol=0)
    with pytest.raises(InputError, match="styles are modern, salsa"):
        train(data, None, tmp_path / "t", opts(steps=1, init=path, train_only=("style.tango",)))
    with pytest.raises(InputError, match="no such parameter"):
        train(data, None, tmp_path / "u", opts(steps=1, init=path, train_only=("wings",)))


def test_seeded_runs_repeat(pairs_dir, base_run, tmp_path):
    """A run repeats the base run (trained earlier in this process, other tests between)
    loss for loss."""
    a = base_run[1]["history"]
    b = train(pairs_dir, load_model_config("tiny"), tmp_path / "b", opts(steps=20), quiet=True)
    assert len(a) >= 2 and [h["loss"] for h in a] == [h["loss"] for h in b["history"]]


def test_no_usable_pairs_is_a_clear_error(tmp_path):
    (tmp_path / "lonely.npz").write_bytes(b"")
    with pytest.raises(InputError, match="no usable"):
        load_pairs(tmp_path, load_model_config("tiny"))


def test_aistpp_layout_is_read_directly(tmp_path):
    rng = np.random.default_rng(0)
    (tmp_path / "motions").mkdir()
    (tmp_path / "wav").mkdir()
    (tmp_path / "splits").mkdir()
    names = [
        "gBR_sBM_cAll_d04_mBR0_ch01",
        "gBR_sBM_cAll_d04_mBR1_ch02",
        "gPO_sBM_cAll_d10_mPO1_ch01",
        "gLH_sBM_cAll_d17_mLH4_ch02",
    ]
    for n in names:
        data = {
            "smpl_loss": 0.0,
            "smpl_poses": rng.normal(scale=0.1, size=(150, 72)),
            "smpl_scaling": np.array([90.0]),
            "smpl_trans": rng.normal(size=(150, 3)) * 10,
        }
        (tmp_path / "motions" / f"{n}.pkl").write_bytes(pickle.dumps(data))
    for mid in ("mBR0", "mBR1", "mPO1", "mLH4"):
        sf.write(tmp_path / "wav" / f"{mid}.wav", DemoTrack("funk", seed=1).render(3)[0], 48000)
    (tmp_path / "splits" / "crossmodal_train.txt").write_text("\n".join(names[:3]))
    (tmp_path / "splits" / "crossmodal_test.txt").write_text(names[3])
    (tmp_path / "splits" / "ignore_list.txt").write_text(names[2])
    tr, va = load_pairs(tmp_path, load_model_config("tiny"))
    assert sorted(p.name for p in tr) == names[:2] and [p.name for p in va] == [names[3]]
    assert np.abs(tr[0].motion[:, :3]).max() < 1.0  # translation divided by the scaling


def test_torchrun_ddp_on_cpu(pairs_dir, tmp_path):
    torchrun = shutil.which("torchrun")
    cmd = ([torchrun] if torchrun else [sys.executable, "-m", "torch.distributed.run"]) + [
        "--nproc_per_node",
        "2",
        "--master_port",
        "29533",
        "-m",
        "livedance",
        "train",
        "--data",
        str(pairs_dir),
        "--config",
        "tiny",
        "--out",
        str(tmp_path / "ddp"),
        "--steps",
        "20",
        "--val-every",
        "10",
        "--batch-size",
        "4",
        "--device",
        "cpu",
        "-q",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert load_checkpoint(tmp_path / "ddp")["step"] == 20


def test_frames_per_token_refolds_a_one_frame_model_into_a_faster_one(
    pairs_dir, base_run, tmp_path
):
    """`--frames-per-token 2` on a fine-tune of a one-frame-per-token model: the refolded
    model (each token the mean of its two frames' embeddings, the head's frame copied)
    starts close to the old model's forecast, at half the tokens; it trains and exports.
    A model that already stacks frames is not refolded again."""
    import torch

    from livedance.errors import InputError
    from livedance.train.loop import model_from_checkpoint

    cfg = load_model_config("tiny")
    init = str(_base(base_run, tmp_path) / "checkpoint.pt")
    train(
        pairs_dir,
        None,
        tmp_path / "k",
        opts(steps=1, lr=1e-9, init=init, frames_per_token=2),
        quiet=True,
    )
    x, music, predict = _predictor(pairs_dir, cfg, tmp_path)
    ck1, one = predict("a")
    ck2, two = predict("k")
    assert ck2["config"]["frames_per_token"] == 2
    assert model_from_checkpoint(ck2).motion.pos.shape[1] == cfg.motion_frames // 2
    scale = float((one - x[:, -1:]).abs().mean())
    # (within a third of how far the old forecast moves from the last input frame)
    assert float((two - one).abs().mean()) < scale / 3, (float((two - one).abs().mean()), scale)
    train(
        pairs_dir, None, tmp_path / "k2", opts(steps=10, init=init, frames_per_token=2), quiet=True
    )
    ck, pred = predict("k2")
    _exports_as(ck, pred, x, music, tmp_path / "k2.onnx")
    with pytest.raises(InputError, match="only a model with one frame per token"):
        train(
            pairs_dir,
            None,
            tmp_path / "k3",
            opts(steps=1, init=str(tmp_path / "k2" / "checkpoint.pt"), frames_per_token=5),
            quiet=True,
        )
    assert torch.isfinite(pred).all()


def test_the_train_command_and_train_options_share_their_defaults():
    """`livedance train`'s flags default to TrainOptions' fields: one set of defaults."""
    from livedance.cli import build_parser

    args = build_parser().parse_args(["train", "--data", "d", "--out", "o", "--config", "tiny"])
    base = TrainOptions()
    for field in (
        "steps",
        "batch_size",
        "lr",
        "seed",
        "device",
        "val_every",
        "max_minutes",
        "noise",
        "rollout",
        "rollout_stride",
        "velocity_weight",
        "speed_weight",
        "snapshot_every",
        "warmup",
        "hypotheses",
        "frames_per_token",
    ):
        assert getattr(args, field) == getattr(base, field), field


def test_a_rollout_target_continues_the_window_it_was_given(pairs_dir):
    """A relative model's target starts from the window's own last frame (a self-fed or
    noised one) and fades into the real continuation; from a real window it is the real
    continuation itself."""
    import torch

    from livedance.model.config import FactConfig
    from livedance.model.fact import FACT, FactIO
    from livedance.train.loop import clip_loss, continuation_weights

    w = continuation_weights(20, 10, torch.device("cpu"))[:, 0]
    assert w[0] > 0.95 and bool((w[1:] <= w[:-1]).all()) and float(w[10:].abs().max()) == 0
    cfg = FactConfig.from_dict(dict(load_model_config("tiny").to_dict(), relative=True))
    pairs, _ = load_pairs(pairs_dir, cfg)
    sampler = WindowSampler(pairs, cfg, seed=1, max_rollout=2, stride=4)
    io = FactIO(FACT(cfg), normalization(sampler, cfg, n=200))
    m, a, _ = (torch.from_numpy(x) for x in sampler.batch(4, 2))
    # An untrained head holds the last frame: against a target that continues from the
    # self-fed window (a still one here) the first frames cost ~nothing, against the real
    # continuation (blend 0: where the dancer really was) they would cost the gap.
    io.eval()  # (no dropout: the two losses see the same forecast)
    with torch.no_grad():
        held = float(clip_loss(io, m, a, None, 2, 4, 0.0, 0.0, blend=10))
        gap = float(clip_loss(io, m, a, None, 2, 4, 0.0, 0.0, blend=0))
        # from real windows the two targets are the same
        real = float(clip_loss(io, m[:, :-8], a[:, :1], None, 0, 4, 0.0, 0.0, blend=10))
        plain = float(clip_loss(io, m[:, :-8], a[:, :1], None, 0, 4, 0.0, 0.0))
    assert held < 0.8 * gap
    assert real == pytest.approx(plain)


def test_a_relative_run_learns_to_continue(pairs_dir, tmp_path):
    cfg = load_model_config("tiny")
    cfg = type(cfg).from_dict(dict(cfg.to_dict(), relative=True, hypotheses=2))
    res = train(
        pairs_dir, cfg, tmp_path / "r", opts(steps=60, rollout=1, rollout_stride=4), quiet=True
    )
    hist = res["history"]
    assert hist[-1]["loss"] < hist[0]["loss"]
    # validation reports continuation, not only L2: the first frame's step against the
    # real one's and the forecast's speed against the real continuation's
    assert {"val_jump", "val_speed", "val_spread"} <= set(hist[-1])
    assert 0 < hist[-1]["val_speed"]
