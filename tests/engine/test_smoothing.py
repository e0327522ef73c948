import math

import numpy as np

from livedance.engine.smoothing import OneEuro, PoseSmoother


def test_one_euro_step_settles_as_its_formula_says():
    """beta = 0: a plain exponential low-pass with alpha = 1 / (1 + tau / dt),
    tau = 1 / (2 pi min_cutoff): after n frames of a unit step, 1 - (1 - alpha)^n."""
    fps, fc = 60.0, 2.0
    f = OneEuro(fps, min_cutoff=fc, beta=0.0)
    f(np.zeros(1))
    alpha = 1.0 / (1.0 + (1.0 / (2 * math.pi * fc)) * fps)
    out = [float(f(np.ones(1))[0]) for _ in range(60)]
    want = [1 - (1 - alpha) ** (n + 1) for n in range(60)]
    assert np.allclose(out, want, atol=1e-12)
    assert f.lag_ms() == 1000 / (2 * math.pi * fc)
    # With beta > 0 the cutoff rises with speed: the same step is followed faster.
    g = OneEuro(fps, min_cutoff=fc, beta=1.0)
    g(np.zeros(1))
    fast = [float(g(np.ones(1))[0]) for _ in range(10)]
    assert fast[4] > out[4]


def test_one_euro_removes_jitter_from_a_real_take_and_keeps_the_motion(cmu_bvh_files):
    from livedance.motion.files import load_motion
    from livedance.motion.rotations import matrix_to_quaternion

    m = load_motion(cmu_bvh_files[5], fps=60)
    rng = np.random.default_rng(0)
    trans = m.trans + rng.normal(0, 0.01, m.trans.shape)  # 1 cm of tracker-like jitter
    quats = matrix_to_quaternion(m.rotations)
    sm = PoseSmoother(60.0, min_cutoff=3.0, beta=2.0)
    out = np.array([sm(t, q)[0] for t, q in zip(trans, quats, strict=True)])

    # Jitter: frame-to-frame acceleration, which the noise dominates.
    def acc(x):
        return float(np.linalg.norm(np.diff(x, 2, axis=0), axis=1).mean())

    assert acc(out) < 0.25 * acc(trans)
    # The motion itself stays: within a few cm of the clean path.
    assert float(np.median(np.linalg.norm(out - m.trans, axis=1))) < 0.03
    # Quaternions stay unit and sign-continuous.
    q = np.array([sm(t, qq)[1] for t, qq in zip(trans[:60], -quats[:60], strict=True)])
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0)
    assert (np.sum(q[1:] * q[:-1], axis=-1) > 0).all()


def test_engine_smooths_every_output_and_reports_the_lag(tiny_model):
    from livedance.audio.demo import DemoSource
    from livedance.engine.runner import Engine
    from livedance.model.defaults import load_seed
    from livedance.model.runtime import FactRuntime
    from livedance.motion.kinematics import forward_kinematics
    from livedance.motion.rotations import quaternion_to_matrix

    runs = {}
    for on in (False, True):
        eng = Engine(
            DemoSource("house", seed=2, realtime=False, seconds=3),
            FactRuntime(tiny_model),
            load_seed(),
            [],
            stride=4,
        )
        eng.controls.smoothing = on
        eng.controls.smoothing_min_cutoff = 2.0
        poses = []
        eng.outputs.append(lambda p, e, poses=poses: poses.append(p))
        eng.run_offline()
        runs[on] = poses
        assert eng.smoothing_lag_ms() == (1000 / (2 * math.pi * 2.0) if on else 0.0)

    def acc(poses):
        x = np.array([p.positions for p in poses])
        return float(np.abs(np.diff(x, 2, axis=0)).mean())

    assert acc(runs[True]) < acc(runs[False])
    p = runs[True][-1]  # positions are the forward kinematics of what is sent
    pos, _ = forward_kinematics(quaternion_to_matrix(p.quats)[None], p.trans[None])
    assert np.allclose(pos[0], p.positions, atol=1e-4)
