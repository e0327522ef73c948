"""The window's frame budget: render scale from the measured frame time, frame cap from the
engine's pressure, both with hysteresis."""

from livedance.render.budget import FrameBudget


def _frames(b: FrameBudget, ms_at_full: float, n: int) -> None:
    """n frames of a scene that costs `ms_at_full` at scale 1 (cost ~ pixel count)."""
    for _ in range(n):
        b.frame_done(ms_at_full * b.scale**2)


def test_a_slow_frame_lowers_the_scale_until_it_fits_and_one_slow_frame_does_not():
    b = FrameBudget(max_fps=60)
    b.frame_done(40.0)  # one slow frame among fast ones: no change
    _frames(b, 4.0, 5)
    assert b.scale == 1.0
    _frames(b, 34.0, 400)  # llvmpipe at 1080p here: ~34 ms a frame
    assert b.scale < 1.0
    assert 34.0 * b.scale**2 <= 0.6 * 1000 / 60 or b.scale == b.min_scale
    assert b.scale >= b.min_scale


def test_the_scale_comes_back_when_frames_get_cheap_without_flapping():
    b = FrameBudget(max_fps=60)
    _frames(b, 34.0, 400)
    low = b.scale
    changes = b.scale_changes
    _frames(b, 14.0, 2000)  # the scene got cheaper: 14 ms at full size
    assert b.scale > low
    final = b.scale
    _frames(b, 14.0, 2000)  # steady: it stays
    assert b.scale == final
    assert 14.0 * b.scale**2 < 0.6 * 1000 / 60
    assert b.scale_changes - changes <= 4


def test_a_fixed_scale_never_moves():
    b = FrameBudget(max_fps=60, scale=0.75, auto=False)
    _frames(b, 100.0, 500)
    assert b.scale == 0.75


def test_the_cap_halves_while_the_engine_is_pressed_and_recovers_when_calm():
    b = FrameBudget(max_fps=60, recover_s=5.0)
    b.engine(True, 0.5)
    assert b.cap == 30.0
    b.engine(True, 0.5)
    b.engine(True, 0.5)
    b.engine(True, 0.5)
    b.engine(True, 0.5)
    assert b.cap == 15.0  # the floor
    for _ in range(9):  # 4.5 calm seconds: not yet
        b.engine(False, 0.5)
    assert b.cap == 15.0
    b.engine(False, 0.5)
    assert b.cap == 20.0
    for _ in range(40):
        b.engine(False, 0.5)
    assert b.cap == 60.0
    assert abs(b.period - 1 / 60) < 1e-9


def test_a_display_cap_below_the_ladder_is_kept():
    b = FrameBudget(max_fps=24)
    b.engine(True, 0.5)
    assert b.cap == 20.0
    for _ in range(20):
        b.engine(False, 0.5)
    assert b.cap == 24.0


def test_overrun_at_the_lowest_scale_lowers_the_cap_which_recovers_only_if_frames_fit():
    b = FrameBudget(max_fps=60, recover_s=1.0)
    # A fixed cost (the upscale pass): 12 ms whatever the scale, 20 ms at full size.
    for _ in range(600):
        b.frame_done(max(12.0, 20.0 * b.scale**2))
    assert b.scale == b.min_scale
    assert b.cap < 60.0  # 12 ms > 60 % of 16.7 ms: it draws less often
    cap = b.cap
    for _ in range(20):  # calm engine, but frames would not fit at 60: the cap stays
        b.engine(False, 0.5)
        for _ in range(10):
            b.frame_done(12.0)
    assert b.cap == cap


def test_a_scale_measured_too_slow_is_not_tried_again_at_once():
    b = FrameBudget(max_fps=60)
    cost = {1.0: 30.0, 0.875: 25.0, 0.75: 8.0, 0.625: 7.0, 0.5: 6.0}  # a cliff at 0.875
    for _ in range(1500):
        b.frame_done(cost[b.scale])
    assert b.scale == 0.75
    assert b.scale_changes <= 3
