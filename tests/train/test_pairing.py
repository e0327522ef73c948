import numpy as np

from livedance.model.config import load_model_config
from livedance.motion.files import load_motion
from livedance.train.data import load_pairs
from livedance.train.pairing import (
    MAX_RATE,
    MIN_RATE,
    build_pairs,
    demo_tracks,
    match_beats,
    pairing_beat_align,
    warp_to_music,
)


def test_match_beats_respects_rate_bounds():
    motion = np.array([0.0, 0.55, 1.0, 1.6, 2.05, 2.7])
    music = np.arange(0, 4, 0.5)
    chain = match_beats(motion, music)
    assert len(chain) >= 4
    for (i1, j1), (i2, j2) in zip(chain, chain[1:], strict=False):
        rate = (motion[j2] - motion[j1]) / (music[i2] - music[i1])
        assert MIN_RATE <= rate <= MAX_RATE and i2 > i1 and j2 > j1


def test_warp_puts_kinematic_beats_on_music_beats(cmu_bvh_files):
    motion = load_motion(cmu_bvh_files[3])
    track = demo_tracks([5], 30)[0]
    w = warp_to_music(motion, track.beats, 30)
    assert w is not None and w.anchors >= 4
    assert MIN_RATE - 1e-6 <= w.rates[0] and w.rates[1] <= MAX_RATE + 1e-6
    rel = track.beats - w.music_start
    rel = rel[(rel >= 0) & (rel < w.motion.duration)]
    warped = pairing_beat_align(w.motion, rel)
    plain = pairing_beat_align(motion.slice(0, len(w.motion)), rel)
    assert warped > plain + 0.05
    assert np.isfinite(w.motion.joints()).all()


def test_build_pairs_holds_out_clips_and_tracks(cmu_bvh_files, tmp_path):
    motions = {f.stem: load_motion(f) for f in cmu_bvh_files[2:5]}
    val_clip = cmu_bvh_files[4].stem
    res = build_pairs(
        motions, demo_tracks([1, 2], 25), demo_tracks([500], 25), {val_clip}, tmp_path, per_motion=2
    )
    assert res["pairs"] >= 6 and res["warped_beat_align"] > res["random_beat_align"]
    val = (tmp_path / "splits" / "val.txt").read_text().split()
    assert val and all(n.startswith(val_clip) and "-500-" in n for n in val)
    assert any("-mirror--" in p.name for p in tmp_path.glob("*.npz"))
    train, valp = load_pairs(tmp_path, load_model_config("tiny"))
    assert {p.name for p in valp} == set(val)
    assert all(p.offset > 0 for p in train)  # music lead-in before the dance starts
    assert all(len(p.features) == p.offset + len(p.motion) for p in train)
