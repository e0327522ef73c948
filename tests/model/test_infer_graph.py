"""The inference graph's two exact savings: the last cross-modal block computes only the
tokens the head reads, and a crew's one music window is encoded once (audio batch 1,
broadcast to the motion batch inside the graph)."""

import numpy as np
import onnxruntime as ort
import pytest
import torch

from livedance.model.config import FactConfig, load_model_config
from livedance.model.defaults import DEFAULT_MODEL, DEFAULT_MODEL_INT8, load_seed
from livedance.model.export import export_onnx, identity_norm
from livedance.model.fact import FACT, FactIO
from livedance.model.runtime import FactRuntime


def full_forward(m: FACT, motion, audio, style, vigour) -> torch.Tensor:
    """FACT's forward as it was before the savings, spelled out: every block on every
    token, the audio encoder on the audio as given (one row per motion row)."""
    cfg = m.cfg
    k, b = cfg.frames_per_token, motion.shape[0]
    x = torch.cat(
        [
            m.motion(motion.reshape(b, cfg.motion_frames // k, -1)),
            m.audio(audio.reshape(b, cfg.audio_frames // k, -1)),
        ],
        dim=1,
    )
    x = x + m.style(style)[:, None] + m.vigour(vigour[:, None])[:, None]
    for blk in m.cross:
        x = x + blk.attn(blk.ln1(x))
        x = x + blk.mlp(blk.ln2(x))
    h, t = cfg.hypotheses, cfg.n_pred // k
    out = m.head(x[:, :t]).reshape(b, t, h, k, cfg.motion_dim).permute(0, 2, 1, 3, 4)
    return out.reshape(b, h, cfg.n_pred, cfg.motion_dim)


def crew_config(frames_per_token: int) -> FactConfig:
    """The tiny preset with everything the shipped model has (styles, vigour,
    hypotheses) and two cross blocks, so the pruned block is not the only one."""
    return FactConfig.from_dict(
        dict(
            load_model_config("tiny").to_dict(),
            cross_layers=2,
            styles=["a", "b", "c"],
            vigour=True,
            hypotheses=3,
            frames_per_token=frames_per_token,
        )
    )


def random_model(cfg: FactConfig) -> FACT:
    torch.manual_seed(0)
    m = FACT(cfg)
    with torch.no_grad():  # the style and vigour rows start at zero or tiny: make them count
        m.style.weight.normal_()
        m.vigour.weight.normal_()
    return m.eval()


def inputs(cfg: FactConfig, b: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(b, cfg.motion_frames, cfg.motion_dim, generator=g),
        torch.randn(1, cfg.audio_frames, cfg.audio_dim, generator=g),
        torch.arange(b) % len(cfg.styles),
        torch.linspace(-1, 2, b),
    )


@pytest.mark.parametrize("frames_per_token", [1, 2])
def test_the_pruned_forward_equals_the_full_one(frames_per_token):
    cfg = crew_config(frames_per_token)
    m = random_model(cfg)
    motion, audio, style, vigour = inputs(cfg, 3)
    many = audio.expand(3, -1, -1)
    with torch.no_grad():
        ref = full_forward(m, motion, many, style, vigour)
        assert ref.shape == (3, cfg.hypotheses, cfg.n_pred, cfg.motion_dim)
        torch.testing.assert_close(m(motion, many, style, vigour), ref, rtol=0, atol=1e-5)
        # One music window for the crew: the same numbers.
        torch.testing.assert_close(m(motion, audio, style, vigour), ref, rtol=0, atol=1e-5)
        # The block on its own: the first n tokens' outputs, every token a key and value.
        x = torch.randn(2, 17, cfg.hidden)
        blk = m.cross[-1]
        torch.testing.assert_close(blk(x, 4), blk(x)[:, :4], rtol=0, atol=1e-6)
        # Training mode runs the full block (dropout 0 here): the same outputs.
        m.train()
        for mod in m.modules():
            if isinstance(mod, torch.nn.Dropout):
                mod.p = 0.0
        torch.testing.assert_close(m(motion, many, style, vigour), ref, rtol=0, atol=1e-5)


@pytest.fixture(scope="module")
def crew_graph(tmp_path_factory):
    cfg = crew_config(1)
    m = random_model(cfg)
    return m, export_onnx(m, identity_norm(cfg), tmp_path_factory.mktemp("g") / "crew.onnx")[0]


def test_the_exported_graph_takes_one_music_window_for_a_crew(crew_graph):
    m, path = crew_graph
    cfg = m.cfg
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    shapes = {i.name: i.shape for i in sess.get_inputs()}
    assert shapes["audio"][0] != shapes["motion"][0]  # its own batch dim
    motion, audio, style, vigour = inputs(cfg, 3, seed=1)
    feed = {"motion": motion.numpy(), "style": style.numpy(), "vigour": vigour.numpy()}
    one = sess.run(["pred"], dict(feed, audio=audio.numpy()))[0]
    many = sess.run(["pred"], dict(feed, audio=np.repeat(audio.numpy(), 3, axis=0)))[0]
    assert one.shape == (3, cfg.n_pred, cfg.motion_dim)
    np.testing.assert_allclose(one, many, rtol=0, atol=1e-5)
    with torch.no_grad():  # ... and both are torch's full computation
        io = FactIO(m, identity_norm(cfg)).eval()
        ref = io(motion, audio.expand(3, -1, -1), style, vigour).numpy()
    np.testing.assert_allclose(one, ref, rtol=0, atol=1e-4)
    # The runtime feeds the crew's music as batch 1.
    rt = FactRuntime(path)
    seen = []
    run = rt.session.run

    def spy(names, f):
        seen.append(f["audio"].shape)
        return run(names, f)

    rt.session = type("Spy", (), {"run": staticmethod(spy)})()
    got = rt.predict_many(motion.numpy(), audio.numpy()[0], ["a", "b", "c"], vigour.tolist())
    assert seen == [(1, cfg.audio_frames, cfg.audio_dim)]
    np.testing.assert_allclose(got, one, rtol=0, atol=1e-5)


def test_a_graph_with_one_batch_dim_still_gets_the_audio_repeated(crew_graph, tmp_path):
    """Older files name the audio's batch "batch" like the motion's: predict_many
    repeats the music to the motion batch for them, as before."""
    import onnx

    m, path = crew_graph
    proto = onnx.load(str(path))
    audio = next(i for i in proto.graph.input if i.name == "audio")
    audio.type.tensor_type.shape.dim[0].dim_param = "batch"
    old = tmp_path / "old.onnx"
    onnx.save(proto, str(old))
    rt, new = FactRuntime(old), FactRuntime(path)
    cfg = m.cfg
    motion, audio_, _, vigour = inputs(cfg, 3, seed=2)
    args = (motion.numpy(), audio_.numpy()[0], ["c", "a", "b"], vigour.tolist())
    np.testing.assert_allclose(rt.predict_many(*args), new.predict_many(*args), atol=1e-5)


def test_the_shipped_model_prunes_its_last_block_and_encodes_a_crews_music_once():
    import onnx

    rt = FactRuntime(DEFAULT_MODEL)
    shapes = {i.name: i.shape for i in rt.session.get_inputs()}
    assert isinstance(shapes["audio"][0], str) and shapes["audio"][0] != shapes["motion"][0]
    cfg = rt.config
    # The cross blocks' MLPs run on every token but the last one's, on the head's only.
    graph = onnx.shape_inference.infer_shapes(onnx.load(str(DEFAULT_MODEL))).graph
    tokens = {
        v.name.split("/")[2]: v.type.tensor_type.shape.dim[1].dim_value
        for v in graph.value_info
        if v.name.startswith("/model/cross.") and v.name.endswith("/mlp/mlp.0/MatMul_output_0")
    }
    all_tokens = (cfg.motion_frames + cfg.audio_frames) // cfg.frames_per_token
    last = f"cross.{cfg.cross_layers - 1}"
    assert tokens.pop(last) == cfg.n_pred // cfg.frames_per_token
    assert len(tokens) == cfg.cross_layers - 1 and set(tokens.values()) == {all_tokens}
    q = FactRuntime(DEFAULT_MODEL_INT8)  # the live default: the same inputs
    assert {i.name: i.shape for i in q.session.get_inputs()} == shapes
    rng = np.random.default_rng(0)
    seed = load_seed()
    motion = np.stack(
        [seed[-cfg.motion_frames :], seed[: cfg.motion_frames], seed[::-1][: cfg.motion_frames]]
    )
    audio = rng.normal(size=(cfg.audio_frames, cfg.audio_dim)).astype(np.float32)
    styles, vigours = ["modern", "salsa", "salsa"], [0.0, 1.0, 2.5]
    got = rt.predict_many(motion, audio, styles, vigours)
    assert got.shape == (3, cfg.n_pred, cfg.motion_dim)
    for i, (style, vigour) in enumerate(zip(styles, vigours, strict=True)):
        rt.set_style(style)
        rt.set_vigour(vigour)
        np.testing.assert_allclose(got[i], rt.predict(motion[i], audio), rtol=0, atol=1e-4)
