"""The causal phrase tracker on demo tracks with known phrases: 8-bar phrases, an intro
without a kick, a drumless breakdown every fourth phrase. Phrase starts and section
changes are found within one beat of the true downbeat (F-measure), each reported two
beats after it; a forced shorter phrase length is followed."""

from __future__ import annotations

import mir_eval
import numpy as np
import pytest

from livedance.audio.demo import DemoTrack
from livedance.features.extractor import track_audio
from livedance.features.phrases import PhraseTracker


def f_measure(est: list[float], ref: list[float], tol: float) -> float:
    """mir_eval's F-measure (one-to-one matching) within `tol` seconds."""
    return float(mir_eval.beat.f_measure(np.asarray(ref), np.asarray(est), tol))


def truth(track: DemoTrack, seconds: float) -> tuple[list[float], list[float]]:
    """The track's phrase starts (every 8th downbeat) and section changes, in seconds."""
    dn = track.downbeats
    end = seconds - 2.0
    phrases = [dn[k] for k in range(0, len(dn), 8) if dn[k] < end]
    sections = [
        dn[k] for k in range(1, len(dn)) if track.section(k) != track.section(k - 1) and dn[k] < end
    ]
    return phrases, sections


@pytest.mark.parametrize("genre, seed, bpm", [("house", 1001, 124.0), ("disco", 1006, 118.0)])
def test_phrases_and_sections_on_demo_tracks(genre, seed, bpm):
    seconds = 130.0  # intro, main, breakdown, main, main, breakdown, back
    track = DemoTrack(genre, seed=seed, bpm=bpm)
    audio, _ = track.render(seconds)
    rep = track_audio(audio, track.sample_rate)
    ref_phrases, ref_sections = truth(track, seconds)
    beat = 60.0 / bpm
    learnt = 16.0  # the first phrase comes once tempo and bar are known
    est_phrases = [t for t, _, _ in rep.phrases if t > learnt]
    est_sections = [t for t, s, _ in rep.phrases if s]
    assert f_measure(est_phrases, [t for t in ref_phrases if t > learnt], beat) >= 0.8
    assert f_measure(est_sections, ref_sections, beat) >= 0.8, (est_sections, ref_sections)
    conf = {s: [c for _, ss, c in rep.phrases if ss == s] for s in (True, False)}
    assert min(conf[True]) >= 0.5 > max(conf[False])  # a section is surer than a count


def test_the_phrase_length_counted_is_the_one_asked_and_a_relock_starts_afresh():
    tr = PhraseTracker(phrase_bars=4)
    starts = []
    rng = np.random.default_rng(0)
    chroma, mfcc = np.ones(12), np.zeros(20)
    for _bar in range(1, 21):
        for pos in (1, 2, 3, 4):
            for _ in range(30):  # a steady groove: no section anywhere
                tr.frame(0.1, 1.0 if pos == 1 else 0.2, 0.5, chroma, mfcc + rng.normal(0, 0.01, 20))
            ph = tr.beat(pos)
            if ph is not None:
                assert not ph.section and ph.length == 4
                starts.append(tr.bar)
    assert np.all(np.diff(starts) == 4), starts
    tr.reset()
    got = []
    for pos in (1, 2, 3):
        tr.frame(0.1, 0.5, 0.5, chroma, mfcc)
        got.append(tr.beat(pos))
    assert got[:2] == [None, None] and got[2] is not None and tr.bar_in_phrase == 1
    with pytest.raises(ValueError, match="phrase_bars 0"):
        PhraseTracker(0)
