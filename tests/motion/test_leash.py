"""The stage leash keeps a wandering root on stage, leaves a dancer on stage alone, and
keeps planted feet from sliding."""

import numpy as np

from livedance.motion.leash import StageLeash, leash_joints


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
    joints[:, :, 1] = 0.5  # feet off the floor: nothing planted
    out = leash_joints(joints, radius=1.0, speed=0.25)
    assert np.abs(out[:, 0, 2]).max() < 1.5


def test_on_stage_dance_is_untouched_and_radius_zero_is_off():
    t = np.arange(3000) / 60.0
    joints = np.zeros((len(t), 24, 3), np.float32)
    joints[:, :, 0] = (0.8 * np.sin(t))[:, None]
    joints[:, :, 1] = 0.5
    assert np.array_equal(leash_joints(joints, radius=1.0), joints)
    lead = StageLeash(radius=0.0)
    assert not lead.update(np.array([50.0, 0.9, 0.0])).any()


def _body(n: int) -> np.ndarray:
    joints = np.zeros((n, 24, 3), np.float32)
    joints[:, :, 1] = 0.9
    joints[:, [7, 8], 1] = 0.08  # ankles
    joints[:, [10, 11], 1] = 0.5  # toes lifted: no foot planted unless a test says so
    return joints


def test_a_planted_foot_that_slides_is_pinned():
    t = np.arange(240) / 60.0
    joints = _body(len(t))
    joints[:, :, 0] += (0.3 * t)[:, None]  # the whole body skates at 0.3 m/s...
    joints[:, 10, 1] = 0.01  # ...with the left foot on the floor
    out = leash_joints(joints, radius=1.0)
    left = out[:, 10, [0, 2]]
    assert np.ptp(left, axis=0).max() < 0.011  # the foot stays where it was planted
    # The body moves as one: bones keep their lengths.
    assert np.allclose(out - out[:, :1], joints - joints[:, :1], atol=1e-5)


def test_steps_travel_and_a_swinging_foot_is_not_held():
    # Walk: each foot planted in turn (still on the floor), the other swinging forward fast;
    # the body travels by its steps, so nothing slides and nothing is changed.
    fps, n = 60, 480
    joints = _body(n)
    step_len, period = 0.4, 30
    for f in range(n):
        k, ph = divmod(f, period)
        planted, swing = (10, 11) if k % 2 == 0 else (11, 10)
        joints[f, planted, 0] = step_len * k
        joints[f, planted, 1] = 0.0
        joints[f, swing, 0] = step_len * (k - 1) + 2 * step_len * ph / period
        joints[f, swing, 1] = 0.1
        joints[f, [0, 1, 2, 3], 0] = step_len * (k + ph / period) - step_len / 2
    out = leash_joints(joints, radius=10.0, fps=fps)
    assert np.allclose(out, joints, atol=1e-6)


def test_the_leash_waits_while_a_foot_is_planted_unless_far_out():
    lead = StageLeash(radius=1.0, fps=60)
    body = _body(1)[0]
    body[10, 1] = 0.0
    lead.update(body[0], body)  # the show starts here
    far = body.copy()
    far[:, 0] += 1.5  # 1.5 m out, standing still on the left foot
    before = lead.update(far[0], far).copy()  # (the jump there is no step: it may pull)
    for _ in range(60):
        off = lead.update(far[0], far).copy()
    assert np.array_equal(off, before)  # a standing dancer is not dragged across the floor
    further = body.copy()
    further[:, 0] += 2.0  # beyond radius + 0.75 m: pulled back even so
    lead.update(further[0], further)
    assert lead.update(further[0], further)[0] < 0
