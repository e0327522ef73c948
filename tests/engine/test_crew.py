"""A crew in the engine: unison dancers match to the frame, canon dancers follow at the
stated lag, free dancers dance their own forecasts from one batched model run, pelvises
stay apart, role changes hand over without a jump, and a crew too big for the machine
falls back to one forecast."""

import numpy as np
import pytest

from livedance.audio.demo import DemoSource
from livedance.config import Config, apply_overrides
from livedance.control.params import ShowControl
from livedance.engine.build import build_engine
from livedance.engine.crew import MIN_GAP_M, place
from livedance.engine.pose import pose_from_vector
from livedance.model.defaults import load_seed, seed_names
from livedance.model.runtime import FactRuntime
from livedance.motion.kinematics import forward_kinematics
from livedance.motion.rotations import quaternion_to_matrix

SEEDS = {n: load_seed(n) for n in seed_names()}


class CountingRuntime(FactRuntime):
    """The real runtime, counting its single and batched runs."""

    singles = 0
    batches: list[int] = []

    def predict(self, motion, audio):
        self.singles += 1
        return super().predict(motion, audio)

    def predict_many(self, motion, audio, styles=None, vigours=None):
        self.batches = [*self.batches, len(motion)]
        return super().predict_many(motion, audio, styles, vigours)


def crew_take(model, seconds=3.0, sets=(), during=None, runtime=None):
    """Every dancer's poses (T, N, 24, 3) and root (T, N, 3) of an offline crew dance;
    `during(eng, tick)` runs before each tick's pose is taken."""
    cfg = apply_overrides(Config(), ["model.stride=4", *sets])
    rt = runtime or FactRuntime(model)
    src = DemoSource("house", seed=2, realtime=False, seconds=seconds)
    eng = build_engine(cfg, src, rt, SEEDS[seed_names()[0]], seeds=SEEDS)
    pos, trans, lags = [], [], []

    def keep(pose, e):
        if during is not None:
            during(e, len(pos))
        pos.append([p.positions for p in pose.dancers])
        trans.append([p.trans for p in pose.dancers])
        lags.append(e.crew._lag.copy())

    eng.outputs.append(keep)
    eng.run_offline()
    return np.array(pos), np.array(trans), np.array(lags), eng


def local(pos, trans):
    """Joint positions relative to the dancer's root on the floor (its place taken off)."""
    off = trans.copy()
    off[..., 1] = 0
    return pos - off[..., None, :]


def test_unison_dancers_match_to_the_frame_and_stand_apart(tiny_model):
    pos, trans, _, eng = crew_take(tiny_model, sets=["crew.dancers=3", "crew.role=unison"])
    assert pos.shape == (180, 3, 24, 3)
    loc = local(pos, trans)
    assert np.allclose(loc[:, 1], loc[:, 0], atol=1e-5)
    assert np.allclose(loc[:, 2], loc[:, 0], atol=1e-5)
    gaps = np.linalg.norm(trans[:, :, None, [0, 2]] - trans[:, None, :, [0, 2]], axis=-1)
    gaps[:, np.arange(3), np.arange(3)] = np.inf
    assert gaps.min() >= MIN_GAP_M - 1e-4
    assert gaps.min() > 1.0  # (a line 1.8 m apart, each within its leash)


def test_canon_dancers_follow_at_the_stated_lag(tiny_model):
    pos, trans, lags, eng = crew_take(
        tiny_model, seconds=5.0, sets=["crew.dancers=3", "crew.role=canon", "crew.canon_beats=1"]
    )
    loc = local(pos, trans)
    beat = 60.0 / eng.bpm() * eng.fps  # ticks per beat at the tempo the tracker found
    last = lags[-1]
    assert abs(last[1] - beat) <= 2 and abs(last[2] - 2 * beat) <= 3
    # Over the last second the lags held still: dancer K is dancer 1 K beats ago.
    steady = np.all(lags[-60:] == last, axis=1).all()
    assert steady
    for k in (1, 2):
        lag = int(last[k])
        t = np.arange(len(loc) - 60, len(loc))
        assert np.allclose(loc[t, k], loc[t - lag, 0], atol=1e-5), k


def test_free_dancers_dance_their_own_from_one_batched_run(tiny_model):
    rt = CountingRuntime(tiny_model)
    singles0 = rt.singles  # (the file's check step at load)
    pos, trans, _, eng = crew_take(
        tiny_model, sets=["crew.dancers=4", "crew.role=free"], runtime=rt
    )
    assert rt.batches and set(rt.batches) == {4}  # every step: all four in one run
    assert rt.singles == singles0
    assert len(rt.batches) == eng.motion.steps
    loc = local(pos, trans)
    for k in (1, 2, 3):  # each its own dance (its own seed)
        assert np.abs(loc[60:, k] - loc[60:, 0]).mean() > 0.01, k


def test_role_changes_hand_over_without_a_jump(tiny_model):
    roles = {60: "unison", 120: "free", 150: "canon"}

    def switch(eng, tick):
        if tick in roles:
            eng.crew.set_role(roles[tick])

    pos, trans, _, eng = crew_take(tiny_model, seconds=4.0, sets=["crew.dancers=3"], during=switch)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1).max(axis=-1)  # (T-1, N): worst joint
    calm = np.percentile(step[:50], 99)
    for tick in roles:
        around = step[tick - 2 : tick + 40]
        assert around.max() <= max(3 * calm, 0.06), (tick, around.max(), calm)


def test_a_crew_too_big_for_the_machine_falls_back_to_unison(tiny_model, caplog):
    cfg = apply_overrides(Config(), ["crew.dancers=4", "crew.role=free"])
    src = DemoSource("house", seed=2, realtime=False, seconds=1)
    eng = build_engine(cfg, src, FactRuntime(tiny_model), SEEDS[seed_names()[0]], seeds=SEEDS)
    eng._offline = False  # (the live tuner's view: steps slower than any stride affords)
    eng.tuner.times.extend([2000.0] * 5)
    window = np.zeros((eng.runtime.config.audio_frames, 35), np.float32)
    fcs = eng._predict_step(window, 0)
    assert len(fcs) == 4  # this step was the crew's
    assert eng.crew.role == "unison" and eng.crew.fallbacks == 1
    assert "falls back to unison" in caplog.text
    assert len(eng._predict_step(window, 0)) == 1  # from now on, one forecast
    # The machine gets room again: after RETRY_S the crew goes free once more.
    eng.tuner.times.extend([5.0] * 10)
    eng._predict_step(window, 0)
    assert eng.crew.role == "unison"  # (not before RETRY_S)
    eng.crew.fell_back_at -= 31.0
    eng._predict_step(window, 0)
    assert eng.crew.role == "free" and "has room again" in caplog.text
    # A role set by hand is never changed back.
    eng.crew.set_role("unison")
    eng.tuner.times.extend([5.0] * 10)
    eng._predict_step(window, 0)
    assert eng.crew.role == "unison"


def test_crew_controls_are_checked_and_refused_by_name(tiny_model):
    cfg = apply_overrides(Config(), ["crew.dancers=3"])
    src = DemoSource("house", seed=2, realtime=False, seconds=1)
    eng = build_engine(cfg, src, FactRuntime(tiny_model), SEEDS[seed_names()[0]], seeds=SEEDS)
    show = ShowControl(eng.controls, seeds=list(SEEDS), styles=[])
    show.crew = eng.crew
    show.set_dancer(2, "energy", 0.5)
    show.set_dancer("3", "seed", seed_names()[1])
    assert eng.crew.dancer(2).energy == 0.5 and eng.crew.dancer(3).reseed
    for args, says in [
        ((4, "energy", 1.0), "dancer 4: this crew has dancers 1 to 3"),
        ((0, "energy", 1.0), "dancer 0: this crew has dancers 1 to 3"),
        ((2, "colour", 1.0), "dancer 2: unknown setting 'colour'"),
        ((2, "energy", 9.0), "dancer 2 energy: 9.0 is outside 0..2"),
        ((2, "seed", "nope"), "dancer 2 seed: 'nope' is not one of"),
    ]:
        with pytest.raises(ValueError, match=says):
            show.set_dancer(*args)
    with pytest.raises(ValueError, match="formation: 'square' is not one of line, arc"):
        show.set("formation", "square")
    show.set("formation", "circle")
    show.action("next_role")
    assert eng.crew.role == "unison"  # (free -> unison)
    solo = ShowControl(eng.controls)
    with pytest.raises(ValueError, match="a solo show has no crew"):
        solo.set_dancer(2, "energy", 1.0)


def test_placing_a_pose_turns_its_root_with_its_joints():
    seed = SEEDS[seed_names()[0]]
    pose = pose_from_vector(seed[30], 0, False, want_euler=True)
    moved = place(pose_from_vector(seed[30], 0, False, want_euler=True), np.array([1.5, -2.0, 1.2]))
    rots = quaternion_to_matrix(moved.quats)[None]
    pos, _ = forward_kinematics(rots, moved.trans[None])
    assert np.allclose(pos[0], moved.positions, atol=1e-4)  # FK of the turned root agrees
    assert not np.allclose(moved.positions, pose.positions)
    bone = lambda p: np.linalg.norm(p[1:] - p[[0] * 23], axis=-1)  # noqa: E731
    assert np.allclose(bone(moved.positions), bone(pose.positions), atol=1e-5)


def test_a_formation_change_walks_the_crew_there_apart(tiny_model):
    from livedance.engine.formation import layout

    def change(eng, tick):
        if tick == 30:
            eng.crew.set_formation("circle")

    pos, trans, _, eng = crew_take(
        tiny_model, seconds=6.0, sets=["crew.dancers=4", "crew.move_bars=1"], during=change
    )
    places = eng.crew.formation.places
    assert not eng.crew.formation.moving and eng.crew.formation_name == "circle"
    want = layout("circle", 4, eng.crew.formation.spacing)[:, :2]
    mirror = want * np.array([-1.0, 1.0])
    got = places[:, :2][np.argsort(eng.crew.formation.slots)]
    assert np.allclose(got, want, atol=1e-6) or np.allclose(got, mirror, atol=1e-6)
    xz = trans[:, :, [0, 2]]
    gaps = np.linalg.norm(xz[:, :, None] - xz[:, None], axis=-1)
    gaps[:, np.arange(4), np.arange(4)] = np.inf
    assert gaps.min() >= MIN_GAP_M - 1e-4
    # The walk: no root jumps more than a walking step (1.5 m/s) plus the dance's own.
    root_step = np.linalg.norm(np.diff(xz, axis=0), axis=-1).max()
    assert root_step < 0.12


def test_a_crew_runs_live_on_its_threads(tiny_model):
    """The real-time engine (audio, model and tick threads) with a free crew of 3 and a
    formation change: every tick carries every dancer, nothing fails or holds."""
    cfg = apply_overrides(Config(), ["crew.dancers=3", "crew.move_bars=0.5"])
    src = DemoSource("house", seed=2, realtime=True, seconds=3)
    rt = CountingRuntime(tiny_model)
    eng = build_engine(cfg, src, rt, SEEDS[seed_names()[0]], seeds=SEEDS, input_latency_s=0.0)
    ticks = []

    def keep(pose, e):
        ticks.append(len(pose.dancers))
        if len(ticks) == 30:
            e.crew.set_formation("v")

    eng.outputs.append(keep)
    eng.run(2.5)
    # (bounded by the engine's own counters: a busy machine may drop ticks, but every
    # tick it made carried the whole crew, and made and dropped ticks cover the run)
    assert set(ticks) == {3} and len(ticks) == eng.stats.ticks
    assert eng.stats.ticks + eng.stats.dropped_ticks >= 0.95 * 2.5 * eng.fps
    assert eng.stats.step_errors == 0
    assert rt.batches and set(rt.batches) == {3}
    assert eng.crew.formation_name == "v" and eng.crew._planned is None


def test_a_crews_poses_in_one_pass_equal_each_dancers_own():
    from livedance.engine.pose import poses_from_vectors

    names = seed_names()
    vecs = np.stack([SEEDS[names[k]][40 + 7 * k] for k in range(3)])
    energy = [1.0, 0.6, 1.4]
    many = poses_from_vectors(vecs, 5, [False, True, False], energy, want_euler=True, project=True)
    for k, p in enumerate(many):
        one = pose_from_vector(vecs[k], 5, k == 1, energy[k], want_euler=True, project=True)
        assert p.held == one.held and p.frame == 5
        for a in ("positions", "quats", "trans", "euler"):
            np.testing.assert_allclose(getattr(p, a), getattr(one, a), atol=1e-5, err_msg=a)
