"""The streaming tracker on real songs, against madmom's offline references
(tests/data/beats, made by tests/data/beats/make_references.py)."""

from pathlib import Path

import mir_eval
import numpy as np

from livedance.bench.features import REAL_SONGS, window_tempi
from livedance.features.extractor import track_file

REFS = Path(__file__).resolve().parents[1] / "data" / "beats"


def test_lets_go_fishin_holds_one_metrical_level(shared_data):
    # 88 BPM with a 3+3+2 figure that reads as 118 and an 8th-note pulse at 176: the
    # tracker used to flip between the three every few bars.
    rep = track_file(shared_data / "music" / REAL_SONGS["lets_go_fishin"])
    ref = np.loadtxt(REFS / "lets_go_fishin.beats.txt")
    beats = np.array(rep.beats)
    assert (
        mir_eval.beat.f_measure(mir_eval.beat.trim_beats(ref), mir_eval.beat.trim_beats(beats))
        >= 0.85
    )
    song = 60.0 / np.median(np.diff(ref))
    # One level after the first 10 s (the last bars slow down: ref 78-87 BPM there).
    tempi = window_tempi(beats, 10.0, 120.0)
    assert len(tempi) == 11
    assert all(abs(t / song - 1) < 0.04 for t in tempi), tempi


def test_vibe_ace_beats_and_bars(shared_data):
    rep = track_file(shared_data / "music" / REAL_SONGS["vibe_ace"])
    ref = np.loadtxt(REFS / "vibe_ace.beats.txt")
    s = mir_eval.beat.evaluate(ref, np.array(rep.beats))
    assert s["F-measure"] >= 0.95 and s["Correct Metric Level Total"] >= 0.95
    assert set(rep.beats_in_bar[20:]) == {1, 2, 3, 4}  # 4/4 from the bar tracker
