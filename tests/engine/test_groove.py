"""Beat sync's groove: the motion clock slows into each beat and hurries between, so the
shown dance's kinematic beats land on the music's beats whatever the model's own timing."""

import numpy as np
import pytest

from livedance.engine.clock import BeatSync


def _clock(sync: BeatSync, bpm: float, frames: int, start: int = 0) -> np.ndarray:
    """Motion-clock steps (motion frames per audio frame) over `frames` frames of a steady
    beat grid; no kinematic beats known, so the loop's rate stays 1x."""
    beat = 3600.0 / bpm
    steps = []
    for f in range(start, start + frames):
        m0 = sync.m
        sync.advance((f % beat) / beat, bpm, int(f // beat))
        steps.append(sync.m - m0)
    return np.array(steps)


def test_groove_slows_on_the_beat_and_keeps_the_dance_tempo():
    bpm, beat = 120.0, 30
    steps = _clock(BeatSync(60.0, groove=0.4), bpm, 20 * beat)[2 * beat :]
    phase = (np.arange(2 * beat, 20 * beat) % beat) / beat
    assert abs(steps.mean() - 1.0) < 0.01  # on average the dance keeps its own tempo
    on_beat = steps[(phase < 0.05) | (phase > 0.95)].mean()
    between = steps[np.abs(phase - 0.5) < 0.05].mean()
    assert on_beat < 0.65 and between > 1.35
    flat = _clock(BeatSync(60.0, groove=0.0), bpm, 4 * beat)
    assert np.allclose(flat, 1.0)


def test_a_slow_accent_dips_deeper():
    """At 84 BPM (43 frames a beat) the accent dips 1.43x deeper than at 120 BPM, so it
    stays the clearest dip in the shown speed; the dance still keeps its tempo."""
    steps = _clock(BeatSync(60.0, groove=0.4), 84.0, 20 * 43)[100:]
    assert abs(steps.mean() - 1.0) < 0.01
    assert 0.40 < steps.min() < 0.47 and steps.max() > 1.5


def test_groove_accents_every_other_beat_above_half_time_tempo_with_hysteresis():
    sync = BeatSync(60.0, groove=0.4)
    steps = _clock(sync, 160.0, 20 * 45)[90:]  # 22.5 frames a beat
    assert sync.half_time
    # the accent's period is two beats: the step pattern repeats every 45 frames
    ac = [np.corrcoef(steps[:-lag], steps[lag:])[0, 1] for lag in (22, 23, 45)]
    assert ac[2] > 0.95 and max(ac[:2]) < 0.0
    _clock(sync, 140.0, 300)  # inside the hysteresis band: still half-time
    assert sync.half_time
    _clock(sync, 130.0, 300)
    assert not sync.half_time


def test_the_groove_evens_out_the_models_own_speed_contour():
    """The model's own dips (here every 35 frames, against a beat of 30) are played
    faster and its peaks slower, so the dip the audience sees is the groove's on the
    beat; over the motion the clock still averages about 1x."""
    sync = BeatSync(60.0, groove=0.4)
    n = 2000
    own = 1.0 + 0.5 * np.sin(2 * np.pi * np.arange(n) / 35.0)  # m/s, per motion frame
    sync.contour = (0, own, float(own.mean()))
    flat, speed = [], []
    for f in range(1200):
        sync.advance((f % 30) / 30, 120.0, f // 30)
        i = int(np.floor(sync.m))
        flat.append(sync.flat)
        speed.append(own[i])
    flat_a, speed_a = np.array(flat), np.array(speed)
    assert np.corrcoef(flat_a, speed_a)[0, 1] < -0.9  # faster through dips, slower at peaks
    shown = speed_a * flat_a  # the shown speed, the groove's accent aside
    assert shown.std() / shown.mean() < 0.6 * speed_a.std() / speed_a.mean()
    assert abs(sync.m / 1200 - 1.0) < 0.06  # about the dance's own tempo
    lo, hi = BeatSync.FLATTEN_RANGE
    assert lo <= flat_a.min() and flat_a.max() <= hi
    off = BeatSync(60.0, groove=0.0)
    off.contour = sync.contour
    off.advance(0.5, 120.0, 0)
    assert off.flat == 1.0  # groove 0: the model's timing is left alone


def test_a_jump_in_the_beat_phase_eases_in():
    sync = BeatSync(60.0, groove=0.4)
    _clock(sync, 120.0, 120)
    acc = []
    for _ in range(10):  # the tracker re-locks half a beat away
        sync.advance(0.0 if not acc else 0.03 * len(acc), 120.0, 4)
        acc.append(sync.accent)
    assert np.abs(np.diff(acc)).max() <= BeatSync.ACCENT_SLEW + 1e-9


@pytest.mark.parametrize("lat", [0, 1, 3, 7])
def test_ahead_predicts_the_motion_time_of_frames_to_come(lat):
    """Latency compensation shows the pose `lat` frames ahead: what the clock will say."""
    bpm = 124.0
    sync = BeatSync(60.0, groove=0.4)
    _clock(sync, bpm, 200)
    want = sync.ahead(lat)
    _clock(sync, bpm, lat, start=200)
    assert abs(sync.m - want) < 0.05


def test_the_shipped_dancer_lands_on_the_beat_with_groove():
    """As played live (the engine offline, beat sync on) on held-out demo music: with the
    groove the kinematic beats land on the music's (BeatAlign), not on a grid half a beat
    away; without it the model's own timing scores about chance."""
    from livedance.audio.demo import DemoTrack
    from livedance.config import Config
    from livedance.engine.offline import dance
    from livedance.model.defaults import default_model_path, load_seed
    from livedance.model.runtime import FactRuntime
    from livedance.motion.kinematic import beat_align, motion_beats

    rt = FactRuntime(default_model_path())
    seed = load_seed()[-rt.config.motion_frames :]
    bpm = 124.0
    audio, beats = DemoTrack("house", seed=1050, bpm=bpm).render(16)
    b = beats[beats < 15] * 60
    half = 0.5 * 3600 / bpm
    score = {}
    for groove in (0.0, 0.4):
        cfg = Config()
        cfg.engine.groove = groove
        take = dance(rt, audio, seed, cfg, 48000, stride=3, frames=15 * 60)
        kb = motion_beats(take.positions)
        kb = kb[kb > 300]  # after the tracker's first lock and the seed
        score[groove] = (beat_align(kb, b), beat_align(kb, b + half))
    own, shifted = score[0.4]
    assert own >= 0.40 and own - shifted >= 0.10, score
    assert own >= score[0.0][0] + 0.15, score
