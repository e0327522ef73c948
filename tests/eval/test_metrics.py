import numpy as np
import pytest

from livedance.eval.metrics import (
    beat_align,
    evaluate,
    frechet_distance,
    geometric_features,
    kinetic_features,
    motion_beats,
    pop_frames,
    smoothness,
    smoothness_vs_real,
)
from livedance.motion.files import load_motion


@pytest.fixture(scope="module")
def real_joints(cmu_bvh_files):
    return [load_motion(f).joints() for f in cmu_bvh_files[1:9]]


def test_kinetic_features_fix_the_acceleration_bug():
    t = np.arange(120) / 60.0
    joints = np.zeros((120, 24, 3))
    joints[:, :, 0] = 2.0 * t[:, None]  # constant velocity 2 m/s along x, far from origin
    joints[:, :, 1] = 5.0
    k = kinetic_features(joints).reshape(24, 3)
    assert np.allclose(k[:, 0], 0.5 * 4.0)  # horizontal KE
    assert np.allclose(k[:, 1], 0.0)  # no vertical motion
    assert np.allclose(k[:, 2], 0.0, atol=1e-9)  # no acceleration (the buggy code: ~p/dt)


def test_geometric_features_use_the_real_frame_time(real_joints):
    g60 = geometric_features(real_joints[0], 60.0)
    assert g60.shape == (36,) and np.all((g60 >= 0) & (g60 <= 1))
    # Speed features depend on the frame time: 120 FPS (the reference bug) doubles speeds.
    g120 = geometric_features(real_joints[0], 120.0)
    assert not np.allclose(g60, g120)


def test_real_against_itself_is_zero_and_frozen_is_large(real_joints):
    same = evaluate(real_joints, real_joints)
    assert same["FID_k"] == pytest.approx(0, abs=1e-6)
    assert same["FID_g"] == pytest.approx(0, abs=1e-6)
    frozen = [np.repeat(j[:1], len(j), axis=0) for j in real_joints[:4]]
    bad = evaluate(frozen, real_joints)
    other = evaluate(real_joints[4:], real_joints[:4])
    # Frozen dance is further from real dance than other real dance is (and has no spread).
    assert bad["FID_k"] > other["FID_k"] and bad["FID_g"] > other["FID_g"]
    assert bad["Dist_k"] < 1e-6
    assert frechet_distance(np.zeros((3, 2)), np.ones((3, 2))) == pytest.approx(2.0)


def test_beat_align_own_beats_beat_shifted_beats(real_joints):
    j = real_joints[1]
    kb = motion_beats(j)
    assert len(kb) > 3
    assert beat_align(kb, kb) == pytest.approx(1.0)
    # "Music" beats at the motion's own beats beat the same beats shifted by 10 frames.
    assert beat_align(kb, kb) > beat_align(kb, kb + 10)
    res = evaluate([j], real_joints, music_beats=[kb.astype(float)])
    assert res["BeatAlign"]["motion_to_music"] == pytest.approx(1.0)
    res2 = evaluate([j], real_joints, music_beats=[kb + 10.0])
    assert res2["BeatAlign"]["music_to_motion"] < res["BeatAlign"]["music_to_motion"]


def test_a_one_frame_jump_is_a_pop_and_real_dance_has_none(real_joints):
    # real modern dance: hardly a frame moves that much faster than the half second
    # around it (one in these 8 clips, a sudden start from stillness)
    pops = sum(len(pop_frames(j)) for j in real_joints)
    assert pops / (sum(len(j) for j in real_joints) / 60) < 0.05
    j = real_joints[0].copy()
    j[100:] += np.array([0.15, 0.0, 0.0])  # the whole body jumps 15 cm in one frame
    assert list(pop_frames(j)) == [99]
    # a fast move that lasts (a quick step over 20 frames) is not a pop
    k = real_joints[0].copy()
    k[100:120] += np.linspace(0, 0.15, 20)[:, None, None] * np.array([1.0, 0.0, 0.0])
    k[120:] += np.array([0.15, 0.0, 0.0])
    assert len(pop_frames(k)) == 0
    r = smoothness_vs_real([j], real_joints)
    assert r["pops_per_s"] == pytest.approx(1 / ((len(j) - 1) / 60), abs=1e-3)
    assert r["pops_per_s_real"] < 0.05
    own = smoothness_vs_real([j], real_joints[:1])  # against the same clip without the jump
    assert own["accel_over_real"] > 1.0 and own["speed_over_real"] > 1.0


def test_smoothness_measures_speed_acceleration_and_jerk():
    t = np.arange(241) / 60.0
    joints = np.zeros((241, 24, 3))
    joints[:, :, 0] = 0.1 * np.sin(2 * np.pi * t)[:, None]  # 1 Hz, 10 cm amplitude
    s = smoothness(joints)
    w = 2 * np.pi
    # means of |v|, |a|, |j| of A sin(wt): 2/pi A w^n (within the discretisation)
    assert s["speed"] == pytest.approx(2 / np.pi * 0.1 * w, rel=0.01)
    assert s["accel"] == pytest.approx(2 / np.pi * 0.1 * w**2, rel=0.02)
    assert s["jerk"] == pytest.approx(2 / np.pi * 0.1 * w**3, rel=0.03)
    assert s["pops_per_s"] == 0.0


def test_the_contact_sheet_marks_the_worst_pop():
    from livedance.bench.dancer import sheet_frames

    t = np.arange(40 * 120) / 60.0
    j = np.zeros((len(t), 24, 3))
    j[:, :, 0] = 0.2 * np.sin(2 * np.pi * t)[:, None]  # a smooth 1 Hz sway
    frames, labels = sheet_frames(j, 2.0)
    assert not any(lab.startswith("POP") for lab in labels)
    j = j.copy()
    j[1000:] += np.array([0.2, 0.0, 0.0])
    frames, labels = sheet_frames(j, 2.0)
    assert frames[-1] == 1000 and labels[-1].startswith("POP  16.7 s")
