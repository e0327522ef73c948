import numpy as np
import pytest

from livedance.errors import InputError
from livedance.motion.motion import SmplMotion
from livedance.motion.npzfile import load_npz, save_npz

RNG = np.random.default_rng(5)


def test_npz_keys_and_round_trip(tmp_path):
    m = SmplMotion.from_axis_angle(
        RNG.normal(scale=0.3, size=(20, 72)), RNG.normal(size=(20, 3)), fps=30.0
    )
    save_npz(m, tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as d:
        assert set(d.files) == {"smpl_poses", "smpl_trans", "joints", "fps"}
        assert d["smpl_poses"].shape == (20, 72) and d["joints"].shape == (20, 24, 3)
        assert np.allclose(d["joints"], m.joints(), atol=1e-5)
    back = load_npz(tmp_path / "m.npz")
    assert back.fps == 30.0
    assert np.allclose(back.joints(), m.joints(), atol=1e-5)


def test_npz_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_npz(tmp_path / "none.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="junk.npz"):
        load_npz(tmp_path / "junk.npz")
    np.savez(tmp_path / "k.npz", poses=np.zeros((2, 72)))
    with pytest.raises(InputError, match="missing key"):
        load_npz(tmp_path / "k.npz")
    np.savez(tmp_path / "inf.npz", smpl_poses=np.full((2, 72), np.inf), smpl_trans=np.zeros((2, 3)))
    with pytest.raises(InputError, match="NaN/inf"):
        load_npz(tmp_path / "inf.npz")
    np.savez(
        tmp_path / "fps.npz",
        smpl_poses=np.zeros((2, 72)),
        smpl_trans=np.zeros((2, 3)),
        fps=np.float32(0),
    )
    with pytest.raises(InputError, match="fps"):
        load_npz(tmp_path / "fps.npz")
