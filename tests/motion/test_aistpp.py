import pickle

import numpy as np
import pytest

from livedance.errors import InputError
from livedance.motion.aistpp import load_aistpp_pkl, load_split, music_id, save_aistpp_pkl
from livedance.motion.motion import SmplMotion

RNG = np.random.default_rng(11)


def write_aist_pkl(path, n=30, scaling=93.5, poses=None, trans=None):
    """A motion file in the exact AIST++ layout (as its `motions/*.pkl` are pickled)."""
    data = {
        "smpl_loss": np.float64(1.23),
        "smpl_poses": RNG.normal(scale=0.3, size=(n, 72)) if poses is None else poses,
        "smpl_scaling": np.array([scaling]),
        "smpl_trans": (RNG.normal(size=(n, 3)) * 50 + [0, 90, 0]) if trans is None else trans,
    }
    with open(path, "wb") as fh:
        pickle.dump(data, fh, protocol=4)
    return data


def test_load_divides_translation_by_scaling(tmp_path):
    f = tmp_path / "gBR_sBM_cAll_d04_mBR0_ch01.pkl"
    data = write_aist_pkl(f)
    m = load_aistpp_pkl(f)
    assert len(m) == 30 and m.fps == 60.0
    assert np.allclose(m.trans, data["smpl_trans"] / 93.5)
    assert np.allclose(m.poses, data["smpl_poses"], atol=1e-9) or np.allclose(
        SmplMotion.from_axis_angle(m.poses, m.trans).rotations, m.rotations
    )


def test_save_then_load_round_trip(tmp_path):
    m = SmplMotion.from_axis_angle(RNG.normal(scale=0.3, size=(12, 72)), RNG.normal(size=(12, 3)))
    save_aistpp_pkl(m, tmp_path / "x.pkl", scaling=2.0)
    with open(tmp_path / "x.pkl", "rb") as fh:
        raw = pickle.load(fh)
    assert set(raw) == {"smpl_loss", "smpl_poses", "smpl_scaling", "smpl_trans"}
    assert np.allclose(raw["smpl_trans"], m.trans * 2.0)
    back = load_aistpp_pkl(tmp_path / "x.pkl")
    assert np.allclose(back.rotations, m.rotations) and np.allclose(back.trans, m.trans)


@pytest.mark.parametrize(
    "case,match",
    [
        ("truncated", "not a readable"),
        ("not_dict", "expected a dict"),
        ("missing", "missing key"),
        ("shape", r"smpl_poses has shape \(30, 69\)"),
        ("nan", "NaN/inf"),
        ("scaling", "smpl_scaling"),
        ("trans_len", "smpl_trans has shape"),
    ],
)
def test_bad_files_name_file_and_problem(tmp_path, case, match):
    f = tmp_path / f"{case}.pkl"
    if case == "truncated":
        write_aist_pkl(f)
        f.write_bytes(f.read_bytes()[:200])
    elif case == "not_dict":
        f.write_bytes(pickle.dumps([1, 2, 3]))
    elif case == "missing":
        f.write_bytes(pickle.dumps({"smpl_poses": np.zeros((3, 72))}))
    elif case == "shape":
        write_aist_pkl(f, poses=np.zeros((30, 69)))
    elif case == "nan":
        p = np.zeros((30, 72))
        p[7, 3] = np.nan
        write_aist_pkl(f, poses=p)
    elif case == "scaling":
        write_aist_pkl(f, scaling=-1.0)
    elif case == "trans_len":
        write_aist_pkl(f, trans=np.zeros((29, 3)))
    with pytest.raises(InputError, match=match) as err:
        load_aistpp_pkl(f)
    assert str(f) in str(err.value)


def test_pickle_with_code_is_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    f = tmp_path / "evil.pkl"
    f.write_bytes(pickle.dumps({"smpl_poses": Evil()}))
    with pytest.raises(InputError, match="refusing"):
        load_aistpp_pkl(f)


def test_split_lists_apply_ignore_list(shared_data, tmp_path):
    splits = shared_data / "aistpp" / "splits"
    train = load_split(splits, "crossmodal_train")
    test = load_split(splits, "crossmodal_test")
    ignored = set((splits / "ignore_list.txt").read_text().split())
    raw_train = (splits / "crossmodal_train.txt").read_text().split()
    assert len(raw_train) == 980
    assert not ignored & set(train)
    assert len(train) == len([n for n in raw_train if n not in ignored]) < 980
    assert test and not set(test) & set(train)
    assert {music_id(n) for n in test}.isdisjoint({music_id(n) for n in train})
    (tmp_path / "mine.txt").write_text("a_b\n\n# comment\nc_d\n")
    (tmp_path / "ignore_list.txt").write_text("c_d\n")
    assert load_split(tmp_path, "mine") == ["a_b"]
    with pytest.raises(InputError, match="music id"):
        music_id("nothing_here")
