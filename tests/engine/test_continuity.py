"""What the audience sees stays continuous: a re-seed crossfades instead of cutting to the
seed's own past, a predicted flip or root jump is dropped, and a fast turn is limited to a
plausible one."""

import numpy as np

from livedance.engine.forecast import MotionState
from livedance.engine.shaping import MAX_STEP_M, MAX_TURN_DEG, limit_motion
from livedance.model.defaults import load_seed, seed_names
from livedance.model.runtime import FactRuntime
from livedance.motion.rotations import axis_angle_to_matrix
from livedance.motion.vector import from_motion_vector, to_motion_vector


def _turns_deg(vec: np.ndarray) -> np.ndarray:
    _, r = from_motion_vector(vec, project=False)
    rel = np.einsum("tjba,tjbc->tjac", r[:-1], r[1:])
    tr = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    return np.degrees(np.arccos(tr))


def _walk(n: int = 20) -> np.ndarray:
    """A root walking 1 m/s along x, turning 2 degrees a frame about y."""
    angles = np.zeros((n + 1, 24, 3))
    angles[:, 0, 1] = np.radians(2.0) * np.arange(n + 1)
    trans = np.stack([np.arange(n + 1) / 60.0, np.full(n + 1, 0.9), np.zeros(n + 1)], 1)
    return to_motion_vector(trans, axis_angle_to_matrix(angles)).astype(np.float32)


def test_ordinary_motion_passes_unchanged():
    v = _walk()
    assert limit_motion(v[1:], v[0]) is not None
    assert np.array_equal(limit_motion(v[1:], v[0]), v[1:])


def test_a_flip_and_a_root_jump_are_dropped_and_a_fast_turn_is_followed():
    v = _walk()
    trans, rots = from_motion_vector(v)
    good = rots.copy()
    flip = axis_angle_to_matrix(np.array([0.0, np.pi * 0.9, 0.0]))
    rots[8:, 0] = flip @ rots[8:, 0]  # the pelvis turns 162 degrees at frame 8, and stays
    turn = axis_angle_to_matrix(np.array([np.radians(60.0), 0.0, 0.0]))
    rots[4:, 3] = turn @ rots[4:, 3]  # the spine turns 60 degrees at frame 4, and stays
    rots[12, 5] = axis_angle_to_matrix(np.array([np.pi * 0.8, 0.0, 0.0]))  # a one-frame knee flip
    trans[5:, 0] += 0.7  # the root jumps 0.7 m at frame 5
    bad = to_motion_vector(trans, rots).astype(np.float32)
    out = limit_motion(bad[1:], bad[0])
    seq = np.concatenate([bad[:1], out])
    assert _turns_deg(seq).max() <= MAX_TURN_DEG + 0.1
    t_out, r_out = from_motion_vector(seq, project=False)
    steps = np.linalg.norm(np.diff(t_out[:, [0, 2]], axis=0), axis=1)
    assert steps.max() <= MAX_STEP_M + 1e-6
    # the motion after the jump keeps its own steps (the jump is dropped, not smeared)
    assert np.allclose(np.diff(t_out[6:, 0]), np.diff(trans[6:, 0]), atol=1e-5)

    def gap_deg(a: np.ndarray, b: np.ndarray) -> float:
        g = np.einsum("ba,bc->ac", a, b)
        return float(np.degrees(np.arccos(np.clip((np.trace(g) - 1) / 2, -1, 1))))

    # the flip is dropped, not played as a spin: the pelvis turns on as it did before it
    # (2 degrees behind: the frame of the flip holds, its own turn goes with the flip)
    assert max(gap_deg(r_out[k, 0], good[k, 0]) for k in range(len(good))) < 2.5
    # a fast turn short of a flip is followed: within ceil(60 / 20) = 3 frames it is there
    _, r_bad = from_motion_vector(bad, project=False)
    assert gap_deg(r_out[7, 3], r_bad[7, 3]) < 1.0


def test_a_crossfaded_reseed_keeps_the_frames_being_shown(tiny_model):
    rt = FactRuntime(tiny_model)
    names = seed_names()
    st = MotionState(rt, load_seed(names[0]), stride=4)
    music = np.zeros((rt.config.audio_frames, rt.config.audio_dim), np.float32)
    for f in range(0, 12, 4):
        st.step(music, max(f, st.c))
    shown = [st.vector_at(f)[0].copy() for f in range(st.c - 3, st.c + 3)]
    st.reseed(load_seed(names[-1]), crossfade=True)
    after = [st.vector_at(f)[0] for f in range(st.c - 3, st.c + 3)]
    for a, b in zip(shown, after, strict=True):  # what plays next is what was to play
        assert np.array_equal(a, b)
    c0 = st.c
    st.step(music, c0)
    # the first new frame follows the frame shown before it, not the seed's pose
    pair = np.stack([st.vector_at(c0)[0], st.vector_at(c0 + 1)[0]])
    assert np.array_equal(pair[0], shown[3])
    assert _turns_deg(pair).max() <= MAX_TURN_DEG + 0.1


class _StepAlong:
    """A scripted stand-in for the model (so the blend's arithmetic can be checked to the
    millimetre): each step forecasts the dancer standing still, the pelvis 1 cm higher
    than the step before (`axis` 1; 0 moves it along x instead)."""

    def __init__(self, config, axis: int = 1) -> None:
        self.config, self.steps, self.axis = config, 0, axis

    def predict(self, history, music):
        self.steps += 1
        trans = np.tile([0.0, 0.0, 0.0], (self.config.n_pred, 1))
        trans[:, self.axis] += 0.01 * self.steps
        return to_motion_vector(trans, np.tile(np.eye(3), (self.config.n_pred, 24, 1, 1)))


def _still_seed(cfg) -> np.ndarray:
    return to_motion_vector(
        np.tile([0.0, 0.0, 0.0], (cfg.motion_frames, 1)),
        np.tile(np.eye(3), (cfg.motion_frames, 24, 1, 1)),
    ).astype(np.float32)


def _shown_x(st: MotionState, frames, axis: int = 1) -> np.ndarray:
    return np.array([st.vector_at(f)[0][axis] for f in frames])


def test_each_forecast_takes_over_within_crossfade_frames_whatever_the_stride(tiny_model):
    """A forecast takes over from the frame after the one shown when it lands, along a
    cubic that starts at the shown pose and velocity, and plays as predicted from
    crossfade_frames + 1 frames on, at every stride (longer than the forecasts' overlap
    too); the first after a crossfaded re-seed takes over across the whole forecast."""
    cfg = FactRuntime(tiny_model).config
    music = np.zeros((cfg.audio_frames, cfg.audio_dim), np.float32)
    seed = _still_seed(cfg)
    n = cfg.n_pred
    for stride, xf in ((n // 2, 3), (n - 2, 6), (n, 6)):  # overlaps n/2, 2 and 0 frames
        st = MotionState(_StepAlong(cfg), seed, stride=stride)
        st.crossfade_frames = xf
        st.step(music, 0)  # forecast 1: x = 1 cm from frame 1
        c0 = st.c
        before = _shown_x(st, range(c0 - 2, c0 + 1))
        st.step(music, c0)  # forecast 2: x = 2 cm from c0 + 1, taking over from 1 cm
        x = _shown_x(st, range(c0 - 2, c0 + cfg.n_pred + 1))
        assert np.array_equal(x[:3], before), f"stride {stride}: shown frames changed"
        np.testing.assert_allclose(x[3 + xf + 1 :], 0.02, atol=1e-6)
        steps = np.diff(x)
        assert (steps >= -1e-7).all(), "the takeover goes back and forth"
        # C1: no frame moves more than the cubic's steepest step (1.5x a linear ramp's)
        # beyond the velocity it took over with
        assert steps[3:].max() <= 1.5 * 0.01 / (xf + 1) + steps[1] + 1e-6, f"stride {stride}"
    st = MotionState(_StepAlong(cfg), seed, stride=2)
    st.crossfade_frames = 6
    st.step(music, 0)
    st.reseed(seed, crossfade=True)
    c0 = st.c
    st.step(music, c0)
    x = _shown_x(st, range(c0 + 1, c0 + cfg.n_pred + 3))
    assert x[6 + 1] < 0.02 - 1e-4  # not yet taken over where an ordinary step would be
    assert (np.diff(x[: cfg.n_pred]) >= -1e-7).all() and x[cfg.n_pred - 1] > x[6 + 1]


def test_a_forecast_that_lands_late_takes_over_from_the_pose_being_shown(tiny_model):
    """The display is already 7.4 frames past the forecast's start when it lands (a slow
    step, a fast beat-sync clock): what was shown stays, and the next frame continues
    from it instead of jumping most of the way to the new forecast."""
    cfg = FactRuntime(tiny_model).config
    music = np.zeros((cfg.audio_frames, cfg.audio_dim), np.float32)
    st = MotionState(_StepAlong(cfg), _still_seed(cfg), stride=4)
    st.crossfade_frames = 10
    st.step(music, 0)
    for _ in range(3):
        st.step(music, st.c)  # settled on the old forecast's positions
    c0 = st.c
    before = _shown_x(st, range(c0, c0 + 9))
    fc = st.predict(music, c0)
    st.land(fc, c0 + 7.4)
    after = _shown_x(st, range(c0, c0 + cfg.n_pred + 1))
    np.testing.assert_array_equal(after[:8], before[:8])  # frames c0 .. c0 + 7: shown
    assert st.late_frames == 7
    jump = abs(after[8] - after[7])
    assert jump < 0.2 * 0.01, f"the first frame after landing jumped {jump * 100:.2f} cm"
    assert st.c >= c0 + 7  # the committed frame is never behind the display


def test_where_the_dancer_stands_on_the_floor_is_the_shown_motions(tiny_model):
    """A forecast that lands 1 cm further along x than the dancer stands (each does, here)
    does not glide the dancer there: the root's horizontal offset is kept, so its own
    steps (none here) carry on from where the dancer is."""
    cfg = FactRuntime(tiny_model).config
    music = np.zeros((cfg.audio_frames, cfg.audio_dim), np.float32)
    st = MotionState(_StepAlong(cfg, axis=0), _still_seed(cfg), stride=4)
    for _ in range(5):
        st.step(music, max(st.c, 0))
    x = _shown_x(st, range(-5, st.c + cfg.n_pred), axis=0)
    np.testing.assert_allclose(x, 0.0, atol=1e-6)


def test_a_forecast_that_lands_after_the_old_one_ran_out_continues_the_held_pose(tiny_model):
    cfg = FactRuntime(tiny_model).config
    music = np.zeros((cfg.audio_frames, cfg.audio_dim), np.float32)
    st = MotionState(_StepAlong(cfg), _still_seed(cfg), stride=4)
    st.step(music, 0)
    c0 = st.c
    held = st.vector_at(c0 + 40)
    assert held[1]  # past the forecast: held
    fc = st.predict(music, c0)
    st.land(fc, c0 + 40.0)  # longer than its whole span: lands on its last frame
    x = _shown_x(st, range(c0, c0 + 60))
    assert np.isfinite(x).all() and np.abs(np.diff(x)).max() < 0.01


def test_the_shipped_dancer_does_not_pop_when_its_forecasts_land_late():
    """The shipped model's forecasts start some 30 cm from the pose shown. Played offline
    with the show's timing (each forecast lands 6 frames, 100 ms, after it is asked for)
    at stride 8 with beat sync: asked early enough, every forecast lands in time; asked
    at the last moment (as a step slower than measured would), each lands 6 frames late.
    Either way no frame jumps (the old engine's pops moved the whole body 8-13 m/s in one
    frame, 4-6 times a second)."""
    from livedance.audio.demo import DemoSource
    from livedance.engine.runner import Engine
    from livedance.eval.metrics import frame_speed, pop_frames
    from livedance.model.defaults import default_model_path

    rt = FactRuntime(default_model_path())
    for late in (False, True):
        eng = Engine(
            DemoSource("house", seed=7, realtime=False, seconds=12), rt, load_seed(), [], stride=8
        )
        eng.step_latency_frames = 6
        if late:
            eng.lead_frames = lambda: 0  # type: ignore[method-assign]
        rows: list[np.ndarray] = []
        eng.outputs.append(lambda pose, _e, keep=rows: keep.append(pose.positions.copy()))
        eng.run_offline()
        j = np.array(rows)[60:]
        # A fast move in a calm passage may count as pops by the metric's 3x-median rule
        # (the re-exported int8 model swings an arm at 2.5-3.8 m/s over frames 154-157 of
        # this take: four in a row); a jump is one frame much faster than both of its
        # neighbours, and there is none.
        assert len(pop_frames(j)) <= 5, f"late={late}: pops at {pop_frames(j)}"
        s = frame_speed(j)
        spike = (s[1:-1] > 1.5) & (s[1:-1] > 2.0 * np.maximum(s[:-2], s[2:]))
        assert not spike.any(), f"late={late}: one-frame jumps at {np.flatnonzero(spike) + 1}"
        assert s.max() < 4.0, "the whole body jumped in a frame"
        # on time nothing is held; 6 frames late, a fast stretch of the beat-sync clock
        # may run past the old forecast for a frame or so
        assert eng.stats.held_frames <= (0.01 * len(rows) if late else 0), late
        assert (eng.motion.late_frames > 5 * eng.motion.steps) == late
