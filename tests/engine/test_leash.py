"""The stage leash keeps a wandering root on stage and leaves a dancer on stage alone."""

import numpy as np

from livedance.engine.leash import StageLeash, leash_joints


def test_drifting_root_is_eased_back_inside_the_radius():
    t = np.arange(600 * 60) / 60.0
    joints = np.zeros((len(t), 24, 3), np.float32)
    joints[:, :, 0] = (0.004 * t)[:, None]  # 2.4 m over 10 minutes, as the model drifts
    joints[:, 1:, 1] = 1.0
    out = leash_joints(joints, radius=1.0, speed=0.25)
    r = np.hypot(out[:, 0, 0], out[:, 0, 2])
    assert r.max() < 1.01 and np.hypot(joints[-1, 0, 0], 0) > 2.3
    # The body moves as one (bones keep their length) and the offset moves slowly.
    assert np.allclose(out[:, 1:] - out[:, :1], joints[:, 1:] - joints[:, :1], atol=1e-5)
    step = np.abs(np.diff(out[:, 0, 0] - joints[:, 0, 0]))
    assert step.max() <= 0.3 / 60  # slow drift: eased back at about the edge speed


def test_a_fast_run_outward_is_held_near_the_edge():
    t = np.arange(20 * 60) / 60.0
    joints = np.zeros((len(t), 24, 3), np.float32)
    joints[:, :, 2] = (1.0 * t)[:, None]  # running away at 1 m/s for 20 s
    out = leash_joints(joints, radius=1.0, speed=0.25)
    assert np.abs(out[:, 0, 2]).max() < 1.5


def test_on_stage_dance_is_untouched_and_radius_zero_is_off():
    t = np.arange(3000) / 60.0
    joints = np.zeros((len(t), 24, 3), np.float32)
    joints[:, :, 0] = (0.8 * np.sin(t))[:, None]
    assert np.array_equal(leash_joints(joints, radius=1.0), joints)
    lead = StageLeash(radius=0.0)
    assert not lead.update(np.array([50.0, 0.9, 0.0])).any()
