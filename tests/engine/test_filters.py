"""The pose filters' energy: a live change is eased in over a few frames, never applied
in one (a step from 0 to 2 threw a hand 0.3-1.1 m between two frames), and a steady
energy shows the pose as it always did."""

import numpy as np

from livedance.engine.controls import Controls
from livedance.engine.filters import ENERGY_EASE_S, PoseFilters, filter_many
from livedance.engine.pose import pose_from_vector
from livedance.model.defaults import load_seed

HANDS = [20, 21, 22, 23]  # wrists and hands


def _hand_steps(filters: PoseFilters, vec: np.ndarray, energies: list[float]) -> np.ndarray:
    c = Controls()
    out = []
    for k, e in enumerate(energies):
        c.energy = e
        out.append(filters(vec, k, False, False, c).positions[HANDS].copy())
    return np.linalg.norm(np.diff(np.array(out), axis=0), axis=-1).max(axis=1)


def test_an_energy_step_is_eased_in_not_applied_in_one_frame():
    vec = load_seed()[-1]
    fps = 60
    asked = [0.0] * 10 + [2.0] * 60  # a MIDI knob thrown from 0 to 2
    steps = _hand_steps(PoseFilters(fps), vec, asked)
    # What the step would have been at once (the old behaviour): the whole change.
    c = Controls()
    at = [pose_from_vector(vec, 0, False, e).positions[HANDS] for e in (0.0, 2.0)]
    whole = float(np.linalg.norm(at[1] - at[0], axis=-1).max())
    assert whole > 0.3  # (a real jump to ease: the seed's arms are off rest)
    assert steps.max() < 0.25 * whole, (steps.max(), whole)
    # ... and it arrives: within 1 % of the asked energy 0.5 s after it was asked.
    f = PoseFilters(fps)
    c.energy = 0.0
    f(vec, 0, False, False, c)
    c.energy = 2.0
    for k in range(int(0.5 * fps)):
        f(vec, k, False, False, c)
    assert abs(f.energy - 2.0) < 0.02 and 3 * ENERGY_EASE_S <= 0.5


def test_a_steady_energy_shows_the_pose_as_before_and_a_crew_eases_each_dancer():
    vec = load_seed()[-1]
    c = Controls()
    c.energy = 0.7
    got = PoseFilters(60)(vec, 0, False, False, c)
    want = pose_from_vector(vec, 0, False, 0.7)
    np.testing.assert_allclose(got.positions, want.positions, atol=1e-6)
    fs = [PoseFilters(60), PoseFilters(60)]
    vecs = np.stack([vec, vec])
    filter_many(fs, vecs, 0, [False, False], False, c, False, [1.0, 1.0])
    filter_many(fs, vecs, 1, [False, False], False, c, False, [0.0, 1.0])
    assert 0.0 < fs[0].energy < 1.0 and fs[1].energy == 1.0
