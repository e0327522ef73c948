import numpy as np
import pytest

from livedance.eval.variety import (
    body_poses,
    crew_unlikeness,
    facing,
    facing_sectors,
    phrase_contrast,
    pose_spread,
    reference,
    unlikeness,
    variety,
    window_spread,
)
from livedance.motion.files import load_motion


@pytest.fixture(scope="module")
def clips(cmu_bvh_files):
    return [load_motion(f).joints() for f in cmu_bvh_files[1:5]]


def _turned(j: np.ndarray, yaw: np.ndarray, shift: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    out = j.copy()
    out[..., 0] = c * j[..., 0] + s * j[..., 2] + shift[0]
    out[..., 2] = -s * j[..., 0] + c * j[..., 2] + shift[1]
    return out


def test_a_held_pose_has_no_spread_and_one_facing(clips):
    still = np.repeat(clips[0][10:11], 600, axis=0)
    assert pose_spread(still) == pytest.approx(0.0, abs=1e-9)
    assert window_spread(still) == pytest.approx(0.0, abs=1e-9)
    assert facing_sectors(still) == 1


def test_body_poses_take_out_place_and_facing(clips):
    j = clips[0][:300]
    yaw = np.linspace(0, 4 * np.pi, len(j))  # two whole turns, and walked 3 m away
    moved = _turned(j, yaw, np.array([3.0, -1.0]))
    assert np.allclose(body_poses(moved), body_poses(j), atol=1e-6)
    # facing follows the turn (a yaw about +y) and a turning dancer faces every sector
    d = np.angle(np.exp(1j * (facing(moved) - facing(j) - yaw)))
    assert np.abs(d).max() < 1e-6
    assert facing_sectors(moved) == 8


def test_real_dance_varies_and_two_clips_differ(clips):
    ref = reference(clips)
    assert 0.1 < ref["pose_spread_m"] < 0.6
    assert 0.0 < ref["window_spread_m"] < ref["pose_spread_m"]
    assert unlikeness(clips[0], clips[0]) == 0.0
    assert ref["unlikeness_m"] > 0.1
    v = variety(clips[0], ref)
    assert v["pose_spread_over_real"] > 0.3
    held = variety(np.repeat(clips[0][:1], len(clips[0]), axis=0), ref)
    assert held["pose_spread_over_real"] == 0.0 and held["facing_sectors"] == 1


def test_crew_of_copies_is_alike(clips):
    ref = reference(clips)
    same = crew_unlikeness([clips[0], clips[0], clips[1]], ref)
    assert same["most_alike_over_real"] == 0.0
    assert same["pairs_m"]["1-3"] > 0.05
    assert 0.0 < same["mean_over_real"] < 1.5


def test_phrase_contrast_sees_a_dance_that_changes_with_its_phrases(clips):
    """Phrases of 16 s: a take that holds one clip's pose per phrase and changes at each
    start scores far over 1; the same poses changing mid-phrase instead score under 1;
    too short a take has nothing to say (nan)."""
    poses = [c[len(c) // 2] for c in clips]
    n, phrase = 60 * 16, 6
    starts = [k * n for k in range(1, phrase)]
    on = np.concatenate([np.repeat(poses[k % len(poses)][None], n, 0) for k in range(phrase)])
    off = np.roll(on, n // 2, axis=0)
    a, b = phrase_contrast(on, starts), phrase_contrast(off, starts)
    assert a["phrase_starts"] == phrase - 1 and a["phrase_contrast"] > 5
    assert b["phrase_contrast"] < 0.5
    assert np.isnan(phrase_contrast(on[:100], [50])["phrase_contrast"])
