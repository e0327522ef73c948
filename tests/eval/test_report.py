"""The dancer report's long run: speed per 10-s window, with the windows that fall in the
demo track's drumless breakdowns counted apart (the dance may take those calmly)."""

import numpy as np

from livedance.eval.report import long_run
from livedance.model.defaults import load_seed, seed_names
from livedance.model.runtime import FactRuntime


def test_long_run_tells_breakdown_windows_from_the_rest(tiny_model):
    rt = FactRuntime(tiny_model)
    seeds = {n: load_seed(n) for n in seed_names()}
    seed = load_seed()[-rt.config.motion_frames :]
    real = [np.cumsum(np.random.default_rng(0).normal(0, 0.01, (600, 24, 3)), axis=0)]
    r = long_run(rt, seed, seeds, real, 4, 70.0)
    # 122 BPM: bars 24-31 (47.2-63.0 s) are the first breakdown; only 50-60 s is mostly in it
    assert r["breakdown_windows"] == [5]
    outside = [w for i, w in enumerate(r["speed_per_10s"]) if i != 5]
    assert r["speed_min_10s_outside_breakdowns"] == round(min(outside), 3)
    assert r["windows_below_0.5_outside_breakdowns"] == sum(w < 0.5 for w in outside)
    assert len(r["speed_per_10s"]) == 6 and not r["nan"]
