"""A `relative` FACT: the window in the dancer's own frame, changes out, turned back."""

import numpy as np
import pytest
import torch

from livedance.model.config import FactConfig, load_model_config
from livedance.model.export import export_onnx
from livedance.model.fact import FACT, FactIO, dancer_frame, from_dancer, to_dancer
from livedance.model.runtime import FactRuntime
from livedance.motion.files import load_motion

RNG = np.random.default_rng(3)


def _tiny(**kw) -> FactConfig:
    return FactConfig.from_dict(dict(load_model_config("tiny").to_dict(), relative=True, **kw))


def _norm(cfg: FactConfig) -> dict:
    return {
        "motion_mean": RNG.normal(scale=0.1, size=cfg.motion_dim).astype(np.float32),
        "motion_std": RNG.uniform(0.5, 2, cfg.motion_dim).astype(np.float32),
        "audio_mean": np.zeros(cfg.audio_dim, np.float32),
        "audio_std": np.ones(cfg.audio_dim, np.float32),
        "velocity_std": RNG.uniform(0.01, 0.1, cfg.motion_dim).astype(np.float32),
        "vigour_mean": np.float32(0.0),
        "vigour_std": np.float32(1.0),
    }


@pytest.fixture(scope="module")
def dance(cmu_bvh_files) -> np.ndarray:
    return load_motion(cmu_bvh_files[3], fps=60).vector().astype(np.float32)


def _yawed(x: np.ndarray, yaw: float, shift: tuple[float, float]) -> np.ndarray:
    """World motion vectors turned by `yaw` about +y and moved by `shift` on the floor."""
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], np.float32)
    out = x.copy()
    out[..., :3] = x[..., :3] @ rot.T
    out[..., 0] += shift[0]
    out[..., 2] += shift[1]
    root = x[..., 3:12].reshape(*x.shape[:-1], 3, 3)
    out[..., 3:12] = (rot @ root).reshape(*x.shape[:-1], 9)
    return out


def test_the_dancer_frame_stands_at_the_origin_facing_z_and_turns_back(dance):
    w = torch.from_numpy(dance[None, 100:160])
    frame = dancer_frame(w[:, -1:])
    c = to_dancer(w, frame)
    last = c[0, -1].numpy()
    assert abs(last[0]) < 1e-6 and abs(last[2]) < 1e-6  # on the floor's origin
    assert abs(last[5]) < 1e-6 and last[11] > 0  # facing +z (root rotation column 2)
    assert last[1] == pytest.approx(float(w[0, -1, 1]))  # height kept
    assert torch.allclose(c[..., 12:], w[..., 12:])  # joints' local rotations unchanged
    assert torch.allclose(from_dancer(c, frame), w, atol=1e-5)
    # The same dance anywhere on the floor, facing anywhere: the same window
    moved = torch.from_numpy(_yawed(dance[None, 100:160], 2.1, (3.0, -1.5)))
    assert torch.allclose(to_dancer(moved, dancer_frame(moved[:, -1:])), c, atol=1e-4)


def test_an_untrained_relative_model_holds_the_last_frame(dance):
    torch.manual_seed(0)
    cfg = _tiny(hypotheses=4)
    io = FactIO(FACT(cfg).eval(), _norm(cfg)).eval()
    w = torch.from_numpy(dance[None, 200 : 200 + cfg.motion_frames])
    a = torch.randn(1, cfg.audio_frames, cfg.audio_dim)
    with torch.no_grad():
        out = io(w, a, None, torch.zeros(1))
    assert out.shape == (1, cfg.n_pred, 219)
    # where an absolute model's first frame lands anywhere, this one's is the last input
    # frame within the head's small initial noise (normalised units of ~0.01)
    assert float((out[0] - w[0, -1]).abs().max()) < 0.1
    absolute = FactConfig.from_dict(dict(cfg.to_dict(), relative=False))
    io_abs = FactIO(FACT(absolute).eval(), _norm(absolute)).eval()
    with torch.no_grad():
        far = io_abs(w, a, None, torch.zeros(1))
    assert float((far[0, 0] - w[0, -1]).abs().max()) > 0.3


def test_a_turned_and_moved_window_gives_the_same_dance_turned_and_moved(dance):
    torch.manual_seed(1)
    cfg = _tiny(hypotheses=3)
    model = FACT(cfg).eval()
    torch.nn.init.normal_(model.head.weight, std=0.05)  # a head that moves
    io = FactIO(model, _norm(cfg)).eval()
    w = dance[None, 300 : 300 + cfg.motion_frames]
    a = torch.randn(1, cfg.audio_frames, cfg.audio_dim)
    yaw, shift = -1.3, (0.7, 2.0)
    with torch.no_grad():
        out = io(torch.from_numpy(w), a, None, torch.zeros(1)).numpy()
        turned = io(torch.from_numpy(_yawed(w, yaw, shift)), a, None, torch.zeros(1)).numpy()
    assert np.abs(out - w[:, -1:]).max() > 0.05  # it does move
    assert np.allclose(turned, _yawed(out, yaw, shift), atol=1e-4)


def test_a_relative_model_exports_and_runs_as_torch_does(dance, tmp_path):
    torch.manual_seed(2)
    cfg = _tiny(hypotheses=4)
    model = FACT(cfg).eval()
    torch.nn.init.normal_(model.head.weight, std=0.05)
    norm = _norm(cfg)
    fp32, _ = export_onnx(model, norm, tmp_path / "rel.onnx", int8=True)
    rt = FactRuntime(fp32)
    assert rt.config.relative
    x = np.stack([dance[k : k + cfg.motion_frames] for k in (10, 90, 170)])
    a = RNG.normal(size=(3, cfg.audio_frames, 35)).astype(np.float32)
    rt.set_vigour(0.5)
    with torch.no_grad():
        ref = FactIO(model, norm)(
            torch.from_numpy(x), torch.from_numpy(a), None, torch.full((3,), 0.5)
        ).numpy()
    assert np.abs(rt.predict(x, a) - ref).max() <= 1e-4


def test_an_absolute_root_starts_at_the_last_frame_and_then_is_the_networks(dance, tmp_path):
    """absolute_root: the root's height and rotation are the network's values, their first
    frame's offset from the last input frame fading out; the joints stay changes."""
    torch.manual_seed(5)
    cfg = _tiny(hypotheses=2, absolute_root=True, n_pred=20)  # (longer than the fade)
    io = FactIO(FACT(cfg).eval(), _norm(cfg)).eval()
    m = torch.from_numpy(dance[None, 50 : 50 + cfg.motion_frames])
    net = torch.randn(1, 2, cfg.n_pred, 219)
    mi, _ = io.inputs(m, torch.zeros(1, cfg.audio_frames, 35))
    out = io.continued(net, mi)
    base = mi[:, None, -1]
    assert float((out[..., 0, 1] - base[..., 1]).abs().max()) < 0.05 * float(
        (net[..., 0, 1] - base[..., 1]).abs().max()
    )
    assert torch.allclose(out[..., -1, 3:12], net[..., -1, 3:12])  # faded out: the values
    assert torch.allclose(out[..., 50], net[..., 50] + base[..., None, 50])  # a joint: change
    fp32, _ = export_onnx(io.model, _norm(cfg), tmp_path / "abs.onnx", int8=True)
    assert FactRuntime(fp32).config.absolute_root
    with pytest.raises(Exception, match="absolute_root"):
        FactConfig.from_dict(dict(cfg.to_dict(), relative=False))


def test_a_pull_draws_the_joints_toward_the_mean_pose_more_as_the_forecast_goes_on(dance):
    torch.manual_seed(6)
    cfg = _tiny(hypotheses=2, absolute_root=True, pull=0.3)
    io = FactIO(FACT(cfg).eval(), _norm(cfg)).eval()
    free = FactIO(FACT(FactConfig.from_dict(dict(cfg.to_dict(), pull=0.0))).eval(), _norm(cfg))
    m = torch.from_numpy(dance[None, 50 : 50 + cfg.motion_frames])
    mi, _ = io.inputs(m, torch.zeros(1, cfg.audio_frames, 35))
    net = torch.randn(1, 2, cfg.n_pred, 219)
    pulled, plain = io.continued(net, mi), free.continued(net, mi)
    base = mi[:, None, -1:]
    # a joint's dimension: (1 - 0.3 t/n) of the way from the mean (0, normalised) to the
    # plain forecast's base; the root's height and rotation (values) are not pulled
    k = 50
    want = plain[..., k] - 0.3 * torch.arange(1, cfg.n_pred + 1) / cfg.n_pred * base[..., k]
    assert torch.allclose(pulled[..., k], want, atol=1e-6)
    assert torch.allclose(pulled[..., 1], plain[..., 1]) and torch.allclose(
        pulled[..., 3:12], plain[..., 3:12]
    )
    with pytest.raises(Exception, match="pull"):
        FactConfig.from_dict(dict(cfg.to_dict(), pull=1.5))
