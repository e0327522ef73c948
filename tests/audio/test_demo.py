import numpy as np
import pytest

from livedance.audio.demo import GENRES, DemoSource, DemoTrack


def drain(src, hop=800):
    out = []
    while (block := src.read(hop)) is not None:
        out.append(block.copy())
    return np.concatenate(out)


def test_deterministic_and_labelled():
    a1, b1 = DemoTrack("house", seed=4).render(10)
    a2, b2 = DemoTrack("house", seed=4).render(10)
    assert np.array_equal(a1, a2) and np.array_equal(b1, b2)
    a3, _ = DemoTrack("house", seed=5).render(10)
    assert not np.array_equal(a1, a3)
    tr = DemoTrack("house", seed=4, bpm=120)
    _, beats = tr.render(10)
    assert np.allclose(np.diff(beats), 0.5) and beats[0] == 0.0


@pytest.mark.parametrize("genre", sorted(GENRES))
def test_every_genre_is_music_in_range(genre):
    tr = DemoTrack(genre, seed=9)
    lo, hi = GENRES[genre].bpm
    assert 80 <= lo <= tr.bpm <= hi <= 140
    audio, beats = tr.render(20)
    assert np.isfinite(audio).all() and np.abs(audio).max() < 1.0
    assert 0.05 < np.sqrt(np.mean(audio**2)) < 0.5
    assert len(beats) == pytest.approx(20 * tr.bpm / 60, abs=1)


def test_breakdown_has_no_drums_and_ramp_changes_tempo():
    tr = DemoTrack("disco", seed=1, bpm=120)
    audio, _ = tr.render(64)
    sr = 48000
    main = audio[int(40 * sr) : int(48 * sr)]  # bars 20-23: main section
    brk = audio[int(50 * sr) : int(62 * sr)]  # bars 25-30: breakdown
    assert tr.section(26) == "breakdown" and tr.section(20) == "main"

    def hf_energy(x):  # hats and snares live above 5 kHz
        spec = np.abs(np.fft.rfft(x))
        f = np.fft.rfftfreq(len(x), 1 / sr)
        return spec[f > 5000].sum() / spec.sum()

    assert hf_energy(brk) < 0.3 * hf_energy(main)
    ramp = DemoTrack("house", seed=2, bpm=100, bpm_end=130, ramp_bars=8)
    _, beats = ramp.render(30)
    ibi = np.diff(beats)
    assert ibi[0] == pytest.approx(0.6) and ibi[-1] == pytest.approx(60 / 130)


def test_demo_source_streams_the_same_track():
    src = DemoSource("funk", seed=3, realtime=False, seconds=4)
    with src:
        got = drain(src)
    ref, _ = DemoTrack("funk", seed=3).render(4)
    assert np.array_equal(got[: len(ref)], ref)


def test_unknown_genre():
    with pytest.raises(ValueError, match="genres: house"):
        DemoTrack("polka")
