import mir_eval
import numpy as np
import pytest

from livedance.audio.demo import DemoTrack
from livedance.bench.features import aubio_beats
from livedance.features.extractor import FeatureExtractor, track_audio

SR = 48000


def score(ref, est):
    s = mir_eval.beat.evaluate(ref, np.asarray(est))
    return s["F-measure"], s["Any Metric Level Total"]


def test_swung_house_no_offbeat_lock_where_plain_aubio_locks():
    # The bench's swung-house clip: plain aubio follows the loud off-beat open hats.
    audio, ref = DemoTrack("swung_house", seed=1002).render(60)
    f_ours, _ = score(ref, track_audio(audio).beats)
    f_aubio, _ = score(ref, aubio_beats(audio))
    assert f_ours >= 0.9
    assert f_aubio < 0.5  # the failure the tracker exists to fix (off-beat lock)


@pytest.mark.parametrize(
    "genre,seed",
    [("boom_bap", 32), ("breakbeat", 33), ("funk", 34), ("live_drums", 35), ("techno", 36)],
)
def test_genres_tracked_at_the_right_tempo(genre, seed):
    tr = DemoTrack(genre, seed=seed)
    audio, ref = tr.render(40)
    rep = track_audio(audio)
    f, amlt = score(ref, rep.beats)
    assert f >= 0.9 and amlt >= 0.9
    assert rep.tempo_bpm == pytest.approx(tr.bpm, rel=0.03)  # no half/double/2-3 tempo


def test_dance_range_folds_slow_music_into_range():
    tr = DemoTrack("boom_bap", seed=37, bpm=86)
    audio, _ = tr.render(30)
    assert track_audio(audio, tempo_min=70, tempo_max=180).tempo_bpm == pytest.approx(86, rel=0.03)
    # A range that excludes 86 BPM reports double time, the dancer's next best choice.
    assert track_audio(audio, tempo_min=100, tempo_max=200).tempo_bpm == pytest.approx(
        172, rel=0.03
    )


def test_grid_holds_through_a_breakdown():
    tr = DemoTrack("disco", seed=38, bpm=120)
    audio, ref = tr.render(70)
    beats = np.array(track_audio(audio).beats)
    brk = (ref >= 50) & (ref < 64)  # bars 25-31: drumless breakdown
    assert tr.section(26) == "breakdown"
    f, _ = score(ref[brk], beats[(beats >= 50) & (beats < 64)])
    assert f >= 0.9


def test_relocks_after_a_new_track():
    a1, b1 = DemoTrack("techno", seed=39, bpm=128).render(25.3)
    a2, b2 = DemoTrack("funk", seed=40, bpm=101, intro=False).render(25)
    audio = np.concatenate([a1, a2])
    beats = np.array(track_audio(audio).beats)
    after = b2 + 25.3
    late = after[after > 25.3 + 6]  # within 6 s of the change
    f, _ = score(late, beats[beats > 25.3 + 6])
    assert f >= 0.9


def test_state_phase_confidence_and_next_beat_prediction():
    audio, ref = DemoTrack("house", seed=41, bpm=125).render(20)
    ex = FeatureExtractor(SR)
    hop = ex.hop
    predictions = []
    for i in range(len(audio) // hop):
        ex.process(audio[i * hop : (i + 1) * hop])
        st = ex.beat
        assert 0.0 <= st.phase < 1.0 and 0.0 <= st.confidence <= 1.0
        if i > 8 * 60 and i % 7 == 0:
            predictions.append((ex.info.time, st.next_beat_time))
    assert st.bpm == pytest.approx(125, rel=0.02) and st.confidence > 0.3
    errs = []
    for now, pred in predictions:
        nxt = ref[ref > now]
        errs.append(abs(pred - nxt[0]) if len(nxt) else 0.0)
    assert np.median(errs) < 0.02 and np.percentile(errs, 95) < 0.05


def test_a_dj_cut_re_locks_within_two_bars_and_a_steady_track_locks_once():
    from livedance.bench.features import relock_times

    rl = relock_times(quick=True)  # cuts to techno 128, breakbeat 174 and funk 100 BPM
    assert rl["unlocked"] == 0
    assert rl["max_lock_bars"] <= 2.0, rl["cuts"]
    # ... and faster tempo evidence does not cut a steady syncopated track
    for genre, seed in (("breakbeat", 45), ("disco", 46)):
        audio, _ = DemoTrack(genre, seed=seed).render(40)
        assert track_audio(audio).tempo_locks == 1, genre
