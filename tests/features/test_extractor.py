import numpy as np
import pytest
import soundfile as sf

from livedance.audio.demo import DemoTrack
from livedance.audio.filesource import FileSource
from livedance.audio.ring import RingBuffer
from livedance.features.extractor import (
    BEAT,
    CHROMA,
    FEATURE_DIM,
    MFCC,
    ONSET_PEAK,
    FeatureExtractor,
    extract_features,
)
from livedance.features.window import RollingWindow

SR = 48000


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    audio, beats = DemoTrack("house", seed=21, bpm=122).render(12)
    f = tmp_path_factory.mktemp("clip") / "clip.flac"
    sf.write(f, audio, SR, format="FLAC", subtype="PCM_24")
    return f, beats


def run(audio, ex=None):
    ex = ex or FeatureExtractor(SR)
    hop = ex.hop
    return np.array(
        [ex.process(audio[i : i + hop]).copy() for i in range(0, len(audio) - hop + 1, hop)]
    )


def test_streaming_equals_offline_on_a_file(clip):
    path, _ = clip
    offline = extract_features(path, SR)
    assert offline.shape[1] == FEATURE_DIM == 35 and offline.dtype == np.float32
    assert len(offline) == pytest.approx(12 * 60, abs=1)
    # Live: the file arriving in 256-frame device blocks through the ring buffer, re-cut
    # into hops by the reader. Read as fast as possible: pacing by the sample clock gives
    # the same samples (tests/audio/test_filesource.py) and only made this take 12 s.
    ex = FeatureExtractor(SR)
    ring = RingBuffer(SR, 1)
    hop = np.zeros((ex.hop, 1), dtype=np.float32)
    live = []
    with FileSource(path, SR, realtime=False) as src:
        while (block := src.read(256)) is not None:
            ring.write(block[:, None])
            while ring.read_into(hop):
                live.append(ex.process(hop[:, 0]).copy())
    live = np.array(live)
    n = min(len(live), len(offline))
    assert n >= len(offline) - 1
    assert np.abs(live[:n] - offline[:n]).max() <= 1e-6


def test_causal_future_audio_changes_nothing():
    audio, _ = DemoTrack("techno", seed=3).render(8)
    cut = 300 * 800
    other = audio.copy()
    other[cut:] = np.random.default_rng(1).normal(0, 0.3, len(audio) - cut)
    a, b = run(audio), run(other)
    assert np.array_equal(a[:300], b[:300])  # frames 0..299 end at sample `cut`
    assert not np.array_equal(a[300:], b[300:])


def test_feature_layout_chroma_onsets_and_beats(clip):
    path, beats = clip
    f = extract_features(path, SR)
    assert set(np.unique(f[:, ONSET_PEAK])) <= {0.0, 1.0}
    assert set(np.unique(f[:, BEAT])) <= {0.0, 1.0}
    # One beat flag per beat once the tracker has locked (after ~3 s).
    n_beats = f[240:, BEAT].sum()
    assert n_beats == pytest.approx(((beats > 4) & (beats < 12)).sum(), abs=2)
    assert f[:, ONSET_PEAK].sum() > n_beats  # kicks, claps and hats all make onsets
    assert np.all(f[:, CHROMA] <= 1.0 + 1e-6) and np.all(f[:, CHROMA] >= 0)
    # A pure A (440 Hz) puts its chroma on pitch class 9.
    t = np.arange(SR * 2) / SR
    a440 = (0.3 * np.sin(2 * np.pi * 440 * t)).astype(np.float32)
    fa = run(a440)
    assert np.argmax(fa[-1, CHROMA]) == 9
    assert fa[-1, MFCC].std() > 0


def test_dc_offset_changes_nothing_that_matters():
    audio, _ = DemoTrack("house", seed=6).render(6)
    plain, shifted = run(audio * 0.5), run(audio * 0.5 + 0.4)
    assert np.isfinite(shifted).all()
    # After the DC blocker settles, the onset envelope is unchanged and, once the tracker
    # has locked (4 s), so are the beats.
    assert np.abs(plain[60:, 0] - shifted[60:, 0]).max() < 0.1 * plain[:, 0].max()
    a, b = np.flatnonzero(plain[240:, 34]), np.flatnonzero(shifted[240:, 34])
    assert len(a) == len(b) and np.abs(a - b).max() <= 1  # beats within one frame


@pytest.mark.parametrize("kind", ["silence", "clipped", "nan", "loud_noise"])
def test_hostile_input_gives_finite_features(kind):
    n = SR * 3
    rng = np.random.default_rng(2)
    if kind == "silence":
        x = np.zeros(n, dtype=np.float32)
    elif kind == "clipped":
        x = np.clip(3 * np.sin(np.arange(n) * 0.05), -1, 1).astype(np.float32)
    elif kind == "nan":
        x = rng.normal(0, 0.1, n).astype(np.float32)
        x[::1000] = np.nan
        x[5::1000] = np.inf
        x = np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)  # sources do this
    else:
        x = rng.normal(0, 10.0, n).astype(np.float32)
    f = run(x)
    assert np.isfinite(f).all()
    if kind == "silence":
        assert f[:, 0].max() == 0.0 and f[:, ONSET_PEAK].sum() == 0
        assert f[:, CHROMA].max() == 0.0


def test_rolling_window_has_no_copy_and_keeps_order():
    w = RollingWindow(4, 2)
    for k in range(10):
        w.push(np.full(2, k, dtype=np.float32))
        v = w.view()
        assert np.shares_memory(v, w._buf)
        expect = [max(j, -1) for j in range(k - 3, k + 1)]
        assert np.array_equal(v[:, 0], [e if e >= 0 else 0 for e in expect])
    assert w.latest()[0] == 9 and w.count == 10


def test_extractor_window_is_the_last_240_frames():
    audio, _ = DemoTrack("disco", seed=4).render(6)
    ex = FeatureExtractor(SR)
    frames = run(audio, ex)
    assert ex.window.view().shape == (240, 35)
    assert np.array_equal(ex.window.view(), frames[-240:])


def test_other_rates_and_bad_config():
    audio, _ = DemoTrack("house", seed=5, sample_rate=44100).render(4)
    ex = FeatureExtractor(44100)
    assert ex.hop == 735
    assert np.isfinite(run(audio, ex)).all()
    with pytest.raises(ValueError, match="not a multiple"):
        FeatureExtractor(44000, 60)
