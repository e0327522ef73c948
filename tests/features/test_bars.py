import mir_eval
import numpy as np
import pytest

from livedance.audio.demo import DemoTrack
from livedance.features.bars import BarTracker
from livedance.features.extractor import FeatureExtractor, track_audio


def downbeat_f(ref, est, after):
    ref, est = np.asarray(ref), np.asarray(est)
    return mir_eval.beat.f_measure(ref[ref > after], est[est > after])


@pytest.mark.parametrize("genre,seed", [("house", 1000), ("breakbeat", 1004), ("funk", 1005)])
def test_downbeats_found_on_demo_tracks(genre, seed):
    # Four on the floor (chords decide), a syncopated break and funk (the kick marks 1).
    audio, beats = DemoTrack(genre, seed=seed).render(50)
    rep = track_audio(audio)
    assert downbeat_f(beats[::4], rep.downbeats, 24.0) >= 0.9  # after the kickless intro
    late = [p for t, p in zip(rep.beats, rep.beats_in_bar, strict=True) if t > 24.0]
    # Once the bar is found, positions count 1-4 one per beat (no skipped or repeated beat).
    assert set(late) == {1, 2, 3, 4}
    assert all((b - a) % 4 == 1 for a, b in zip(late[:-1], late[1:], strict=True))


def test_bar_phase_restarts_after_a_cut_to_a_new_track():
    a1, b1 = DemoTrack("funk", seed=44, bpm=98).render(30.3)
    a2, b2 = DemoTrack("house", seed=45, bpm=126, intro=False).render(30)
    rep = track_audio(np.concatenate([a1, a2]))
    assert np.all(np.diff(rep.beats) > 0.2)  # the re-lock never fires a beat backwards
    late = b2[::4] + 30.3
    assert downbeat_f(late[late > 42], [d for d in rep.downbeats if d > 42], 42) >= 0.9


def test_evidence_of_three_beat_bars_gives_three_four():
    bt = BarTracker()
    chroma_a, chroma_b = np.eye(12)[0], np.eye(12)[7]
    positions = []
    for k in range(60):  # a chord change and a kick on every third beat
        positions.append(bt.beat(k))  # the beat fires, then its interval's frames follow
        for f in range(30):
            ch = chroma_a if (k // 3) % 2 else chroma_b
            kick = 1.0 if (k % 3 == 0 and f < 3) else 0.05
            bt.frame(ch, kick, 0.3 if f < 3 else 0.05, 30.0)
    assert bt.meter == 3
    assert positions[-9:] == [1, 2, 3] * 3


def test_beat_state_carries_bar_position_per_frame():
    audio, _ = DemoTrack("disco", seed=46, bpm=120).render(30)
    ex = FeatureExtractor()
    hop = ex.hop
    downbeats = 0
    for i in range(len(audio) // hop):
        ex.process(audio[i * hop : (i + 1) * hop])
        st = ex.beat
        assert 0 <= st.beat_in_bar <= st.bar_beats
        if st.downbeat:
            assert st.beat and st.beat_in_bar == 1
            downbeats += 1
    assert downbeats >= 8
