"""The show timed in real time here (`show.timing`): what offline runs' `auto` plays by."""

from livedance.config import Config
from livedance.show.timing import show_timing


def test_show_timing_is_a_real_time_take_of_the_shows_engine(tiny_model):
    cfg = Config()
    cfg.model.stride_min = 2
    t = show_timing(tiny_model, cfg, seconds=2.0)
    # ~60 ticks a second ran (a VM may drop a few), each with the stride then in use
    assert 90 <= len(t.strides) <= 125, len(t.strides)
    assert all(2 <= s <= 20 for s in t.strides) and 2 <= t.stride <= 20
    # every landed step's delay from asking to landing is on record, in audio frames
    assert len(t.land_frames) >= 5
    assert all(0 <= f < 60 for f in t.land_frames), t.land_frames
