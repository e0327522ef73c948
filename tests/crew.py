"""Crew poses for tests of the outputs, made as the crew engine makes them: each dancer's
Pose from a motion vector of the shipped seeds (real dance, a different seed or moment
per dancer) through `pose_from_vector`, placed on the stage in a line (positions and
root moved along x), numbered, and dancer 1's Pose carrying the crew."""

from __future__ import annotations

import numpy as np

from livedance.engine.pose import Pose, pose_from_vector
from livedance.model.defaults import load_seed, seed_names

SPACING_M = 1.8


def _seeds() -> list[np.ndarray]:
    if not hasattr(_seeds, "cache"):
        _seeds.cache = [load_seed(n) for n in seed_names()]  # type: ignore[attr-defined]
    return _seeds.cache  # type: ignore[attr-defined]


def crew_tick(
    n: int, frame: int, seconds: float | None = None, phase: float = 0.0, euler: bool = True
) -> Pose:
    """Tick `frame` of a crew of `n` (1: a solo pose, crew empty): dancer 1's Pose with
    every dancer's in `crew`. Dancer k stands (k - 1) * SPACING_M along x."""
    seeds = _seeds()
    seconds = frame / 60.0 if seconds is None else seconds
    poses = []
    for k in range(1, n + 1):
        seed = seeds[(k - 1) % len(seeds)]
        vec = seed[(frame + 17 * (k - 1)) % len(seed)]
        p = pose_from_vector(vec, frame, False, want_euler=euler)
        place = np.array([(k - 1) * SPACING_M, 0.0, 0.0], np.float32)
        p.positions += place
        p.trans += place
        p.seconds, p.phase, p.dancer = seconds, phase, k
        poses.append(p)
    if n > 1:
        poses[0].crew = tuple(poses)
    return poses[0]
