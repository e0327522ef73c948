"""The dancer report's long run: speed per 10-s window, with the windows that fall in the
demo track's drumless breakdowns counted apart (the dance may take those calmly)."""

import numpy as np

from livedance.bench.dancer import Play, long_run
from livedance.config import Config
from livedance.model.defaults import load_seed, seed_names
from livedance.model.runtime import FactRuntime


def test_long_run_tells_breakdown_windows_from_the_rest(tiny_model):
    rt = FactRuntime(tiny_model)
    seeds = {n: load_seed(n) for n in seed_names()}
    seed = load_seed()[-rt.config.motion_frames :]
    real = [np.cumsum(np.random.default_rng(0).normal(0, 0.01, (600, 24, 3)), axis=0)]
    # 61 s: the six whole 10-s windows (0-60 s) and a frame to spare
    r = long_run(rt, seed, seeds, real, Play(Config(), 4), 61.0)
    # 122 BPM: bars 24-31 (47.2-63.0 s) are the first breakdown; only 50-60 s is mostly in it
    assert r["breakdown_windows"] == [5]
    outside = [w for i, w in enumerate(r["speed_per_10s"]) if i != 5]
    assert r["speed_min_10s_outside_breakdowns"] == round(min(outside), 3)
    assert r["windows_below_0.5_outside_breakdowns"] == sum(w < 0.5 for w in outside)
    assert len(r["speed_per_10s"]) == 6 and not r["nan"]
    # the body's own motion and the root's travel are each part of the whole speed
    assert 0 < r["body_speed_mean"] <= r["speed_mean"] + r["root_travel_speed_mean"] + 1e-3
    # variety against the reference dance, per minute, and how far the engine moved the
    # forecasts (every landed one counted)
    v = r["variety"]
    assert len(v["pose_spread_per_minute_over_real"]) == 1
    assert v["pose_spread_m"] > 0 and 1 <= v["facing_sectors"] <= 8
    sh = r["shaping"]
    assert sh["forecasts"] > 61 * 60 / 4 * 0.7 and sh["takeover_changed_cm"] >= 0


def test_one_step_measures_the_forecast_against_the_real_continuation(tiny_model):
    """A clip rising at a steady 0.6 m/s (1 cm a frame): the real figures are exact, the
    model's are finite, and holding the last frame is off by the mean of 1..n_pred cm."""
    from livedance.audio.demo import DemoTrack
    from livedance.bench.dancer import one_step
    from livedance.motion.motion import SmplMotion

    rt = FactRuntime(tiny_model)
    cfg = rt.config
    t = 3 * cfg.motion_frames
    rots = np.broadcast_to(np.eye(3), (t, 24, 3, 3)).copy()
    trans = np.zeros((t, 3))
    trans[:, 1] = 0.9 + np.arange(t) * 0.01
    audio, beats = DemoTrack("house", seed=1050, bpm=124).render(t / 60 + 1)
    r = one_step(rt, {"05_99": SmplMotion(rots, trans, 60.0)}, [("house", audio, beats)], 5)
    assert r["windows"] == 5
    assert r["real_frame_step_cm"] == 1.0
    assert r["real_continuation_speed_m_s"] == 0.6
    assert r["hold_last_frame_error_cm"] == round((cfg.n_pred + 1) / 2, 2)
    assert all(np.isfinite(r[k]) for k in ("first_frame_jump_cm", "pose_error_cm"))


def test_the_report_refuses_a_style_the_model_does_not_know(tiny_model, tmp_path):
    """`bench dancer --style NAME`: a name the model lacks is a clear error before any
    take is danced (the default model has no styles; a styled one names its own)."""
    import pytest

    from livedance.bench.dancer import dancer_report
    from livedance.errors import InputError

    with pytest.raises(InputError, match="no styles \\(asked for 'salsa'\\)"):
        dancer_report(tiny_model, tmp_path, None, live_stride=8, quick=True, style="salsa")
