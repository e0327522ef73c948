"""Crew formations: layouts keep their spacing with the leader in front, walks between any
two formations keep every pair of origins clear at every tick at a walking pace, a change
mid-walk carries on without a jump, and `separate` parts pelvises that still meet."""

import itertools
import math
import time

import numpy as np
import pytest

from livedance.config import FORMATIONS
from livedance.engine import formation
from livedance.engine.formation import WALK_SPEED, Formation, layout, separate

FPS = 60.0


def _gaps(xz: np.ndarray) -> np.ndarray:
    """Pairwise distances (n, n) of (n, 2), inf on the diagonal."""
    d = np.hypot(*(xz[:, None, :] - xz[None, :, :]).transpose(2, 0, 1))
    d[np.eye(len(xz), dtype=bool)] = np.inf
    return d


def _walk(f: Formation) -> np.ndarray:
    """Every tick of the walk in progress, its start included (T + 1, n, 3)."""
    out = [f.places]
    while f.moving:
        out.append(f.tick())
    return np.array(out)


def _min_gap_per_tick(path: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(path.shape[1], 1)
    d = path[:, i, :2] - path[:, j, :2]
    return np.hypot(d[..., 0], d[..., 1]).min(axis=1)


def _speeds(path: np.ndarray) -> np.ndarray:
    step = np.diff(path[:, :, :2], axis=0)
    return np.hypot(step[..., 0], step[..., 1]) * FPS


# -- layouts --


@pytest.mark.parametrize("name", FORMATIONS)
@pytest.mark.parametrize("spacing", [1.4, 1.8, 2.5])
def test_layout_keeps_the_spacing_and_is_centred(name, spacing):
    for n in range(1, 9):
        places = layout(name, n, spacing)
        assert places.shape == (n, 3)
        assert np.abs(places[:, :2].mean(axis=0)).max() < 1e-9  # centred on the stage
        assert np.all(np.abs(places[:, 2]) <= math.pi + 1e-12)
        if n == 1:
            assert np.allclose(places, 0.0)
            continue
        near = _gaps(places[:, :2]).min()
        assert near >= spacing - 1e-9  # no two dancers closer than the spacing
        if name != "facing" or n > 2:
            # ... and neighbours at the spacing itself (the shape is no looser than asked).
            assert near == pytest.approx(spacing, abs=1e-9)
        assert places[:, 1].max() <= 2.0 * spacing  # the crew's front near z = 0


def test_leader_stands_at_the_prominent_place():
    for n in range(2, 9):
        line, arc, v = layout("line", n, 1.8), layout("arc", n, 1.8), layout("v", n, 1.8)
        circle, facing = layout("circle", n, 1.8), layout("facing", n, 1.8)
        # line and arc: the middle (one of the middle two for an even crew).
        assert abs(line[0, 0]) == pytest.approx(np.abs(line[:, 0]).min())
        assert abs(arc[0, 0]) == pytest.approx(np.abs(arc[:, 0]).min())
        # v: the point, in front of everyone else.
        assert np.all(v[0, 1] > v[1:, 1] + 1.0)
        # circle (3+): upstage, facing the audience across the circle's centre.
        if n >= 3:
            assert circle[0, 1] == pytest.approx(circle[:, 1].min())
            assert circle[0, 2] == pytest.approx(0.0, abs=1e-9)
        # facing: the front of the line on -x.
        assert facing[0, 0] < 0 and facing[0, 1] == pytest.approx(facing[:, 1].max())


def test_layouts_face_the_right_way():
    def forward(yaw):  # yaw 0 faces +z; x is the dancer's left
        return np.stack([np.sin(yaw), np.cos(yaw)], axis=-1)

    for n in range(2, 9):
        assert np.allclose(layout("line", n, 1.8)[:, 2], 0.0)
        assert np.allclose(layout("v", n, 1.8)[:, 2], 0.0)
        # circle: everyone faces its centre (the centroid).
        c = layout("circle", n, 1.8)
        to_centre = -c[:, :2] / np.hypot(c[:, 0], c[:, 1])[:, None]
        assert np.allclose(forward(c[:, 2]), to_centre, atol=1e-9)
        # arc: everyone faces one point downstage of the whole arc (its centre), the
        # middle further upstage than the ends.
        a = layout("arc", n, 1.8)
        f = forward(a[:, 2])
        end = int(np.argmax(np.abs(a[:, 0])))  # the end dancer's line of sight meets x = 0
        centre = a[end, :2] + f[end] * (-a[end, 0] / f[end, 0])
        rays = centre - a[:, :2]
        assert np.allclose(rays / np.hypot(rays[:, 0], rays[:, 1])[:, None], f, atol=1e-9)
        assert centre[1] > a[:, 1].max()
        if n >= 3:
            assert a[0, 1] < a[np.argmax(np.abs(a[:, 0])), 1]
        # facing: two lines, each facing the other across the stage.
        fa = layout("facing", n, 1.8)
        assert np.allclose(forward(fa[:, 2])[:, 0], -np.sign(fa[:, 0]), atol=1e-9)
        assert len(np.unique(fa[:, 0].round(9))) == 2


def test_unknown_formation_names_itself_and_the_choices():
    with pytest.raises(ValueError) as err:
        layout("square", 4, 1.8)
    assert "'square'" in str(err.value) and all(name in str(err.value) for name in FORMATIONS)
    f = Formation(4, 1.8)
    with pytest.raises(ValueError, match="square"):
        f.change("square", 120)
    assert not f.moving and f.name == "line"
    with pytest.raises(ValueError, match="pentagon"):
        Formation(4, 1.8, name="pentagon")


# -- walks --


@pytest.mark.parametrize("spacing", [1.8, 1.4])
def test_every_walk_keeps_every_pair_clear_at_every_tick(spacing):
    """All ordered pairs of formations, n = 2..8: origins stay min_gap + 2 * leash apart
    (1.5 m; at spacing 1.4 the formations are spread to that clearance themselves)."""
    moved = []
    for n in range(2, 9):
        for a, b in itertools.permutations(FORMATIONS, 2):
            f = Formation(n, spacing, fps=FPS, min_gap=0.6, leash=0.45, name=a)
            assert f.clearance == pytest.approx(1.5)
            f.change(b, 240)
            path = _walk(f)
            where = f"{n} dancers, {a} -> {b}"
            assert _min_gap_per_tick(path).min() >= f.clearance - 1e-9, where
            speed = _speeds(path)
            assert speed.max() <= WALK_SPEED + 1e-9, where
            assert f.peak_speed == pytest.approx(speed.max()), where
            # It arrives: the formation (or its mirror image), the leader in slot 0.
            want = layout(b, n, f.spacing)
            if f.mirrored:
                want = want * [-1.0, 1.0, -1.0]
            assert np.allclose(path[-1, :, :2], want[f.slots, :2], atol=1e-9), where
            assert np.allclose(np.cos(path[-1, :, 2] - want[f.slots, 2]), 1.0), where
            assert (f.slots[0] == 0) != f.leader_moved, where
            if f.leader_moved:
                moved.append(where)
    # The leader keeps the prominent place, but for a few walks between formations packed
    # right at the clearance where it would have to walk straight through a neighbour.
    assert len(moved) == (0 if spacing == 1.8 else 4), moved


def test_breathing_alone_keeps_every_pair_clear(monkeypatch):
    """The fallback where detours find nothing: the crew spreads about its centroid."""
    monkeypatch.setattr(formation, "_detours", lambda xz, bump, clearance, detour: None)
    breathed = 0
    for n in (3, 5, 8):
        for a, b in itertools.permutations(FORMATIONS, 2):
            f = Formation(n, 1.4, name=a)
            f.change(b, 240)
            path = _walk(f)
            assert _min_gap_per_tick(path).min() >= f.clearance - 1e-9, (n, a, b)
            assert _speeds(path).max() <= WALK_SPEED + 1e-9
            breathed += f.breathed
    assert breathed > 10


def test_walk_starts_and_stops_at_rest_and_eases_in_between():
    f = Formation(8, 1.8, name="line")
    f.change("circle", 240)
    path = _walk(f)
    speed = _speeds(path)
    assert speed[0].max() < 0.01 and speed[-1].max() < 0.01  # from rest, to rest
    assert speed.max() > 0.5  # (it did walk)
    # Smooth: no tick's velocity differs from the one before by more than a walker's
    # acceleration allows (a slide or a kink would).
    vel = np.diff(path[:, :, :2], axis=0) * FPS
    acc = np.hypot(*np.diff(vel, axis=0).transpose(2, 0, 1)) * FPS
    assert acc.max() < 5.0
    # Nobody stands still while the others walk, then jumps: each speed profile rises
    # and falls once, about the middle.
    for k in range(8):
        if speed[:, k].max() > 0.1:
            top = int(np.argmax(speed[:, k]))
            assert 0.25 * len(speed) < top < 0.75 * len(speed)


def test_a_long_walk_in_too_few_frames_takes_longer_at_a_walking_pace():
    f = Formation(8, 1.8, name="line")
    f.change("v", 10)
    path = _walk(f)
    travel = np.hypot(*(path[-1, :, :2] - path[0, :, :2]).T).max()
    assert travel > 3.0
    assert f.duration > 10 and len(path) == f.duration + 1
    assert _speeds(path).max() <= WALK_SPEED + 1e-9
    # Not slower than it needs to be either: at most twice the straight walk's time.
    assert f.duration / FPS < 2.0 * 1.875 * travel / WALK_SPEED


def test_yaw_turns_the_shortest_way_smoothly():
    # Two dancers: from facing each other across x (circle) to facing front (line).
    f = Formation(2, 1.8, name="circle")
    y0 = f.places[:, 2]
    f.change("line", 120)
    path = _walk(f)
    step = (np.diff(path[:, :, 2], axis=0) + math.pi) % (2 * math.pi) - math.pi
    turned = np.abs(step.sum(axis=0))
    shortest = np.abs((path[-1, :, 2] - y0 + math.pi) % (2 * math.pi) - math.pi)
    assert np.allclose(turned, shortest) and np.all(shortest <= math.pi / 2 + 1e-9)
    assert np.all(np.abs(step[0]) < 1e-3) and np.all(np.abs(step[-1]) < 1e-3)
    assert np.all(step * np.sign(step.sum(axis=0)) >= -1e-12)  # one way, no wobble


def test_assignment_is_the_least_travel_among_walks_that_do_not_meet_head_on():
    n = 5
    start = layout("v", n, 1.8)
    f = Formation(n, 1.8, name="v")
    f.change("facing", 240)
    target = layout("facing", n, f.spacing)
    if f.mirrored:
        target = target * [-1.0, 1.0, -1.0]
    chosen = np.hypot(*(start[:, :2] - target[f.slots, :2]).T).sum()
    p = start[:, :2]
    for rest in itertools.permutations(range(1, n)):
        slots = np.array((0, *rest))
        q = target[slots, :2]
        dp, dq = p[:, None] - p[None], q[:, None] - q[None]
        if ((dp * dq).sum(axis=2) >= -1e-9).all():
            assert chosen <= np.hypot(*(p - q).T).sum() + 1e-9


def test_change_to_where_the_crew_stands_does_not_walk():
    f = Formation(6, 1.8, name="arc")
    before = f.places
    f.change("arc", 240)
    assert not f.moving and f.duration == 0
    assert np.allclose(f.tick(), before)


def test_a_change_mid_walk_carries_on_without_a_jump():
    f = Formation(8, 1.8, fps=FPS, name="line")
    f.change("circle", 240)
    path = [f.places]
    for _ in range(f.duration // 2):
        path.append(f.tick())
    k = len(path) - 1  # the tick of the change: the steps before and after it
    f.change("v", 240)
    assert f.moving and f.carried == 1.0
    path.extend(_walk(f)[1:])
    path = np.array(path)
    step = np.diff(path[:, :, :2], axis=0)
    assert np.hypot(*step.transpose(2, 0, 1)).max() * FPS <= WALK_SPEED + 1e-9
    assert np.hypot(*(step[k] - step[k - 1]).T).max() * FPS < 0.1  # velocity carried on
    assert _min_gap_per_tick(path).min() >= f.clearance - 1e-9
    want = layout("v", 8, 1.8) * ([-1.0, 1.0, -1.0] if f.mirrored else 1.0)
    assert np.allclose(path[-1, :, :2], want[f.slots, :2])


def test_changes_at_any_moment_keep_the_clearance_and_the_pace():
    rng = np.random.default_rng(33)
    for n, spacing in ((8, 1.4), (6, 1.8), (3, 2.2)):
        f = Formation(n, spacing, name=str(rng.choice(FORMATIONS)))
        path = [f.places]
        for _ in range(25):
            f.change(str(rng.choice(FORMATIONS)), int(rng.integers(1, 400)))
            for _ in range(int(rng.integers(1, 90))):
                path.append(f.tick())
        path.extend(_walk(f)[1:])
        path = np.array(path)
        assert _min_gap_per_tick(path).min() >= f.clearance - 1e-9
        assert _speeds(path).max() <= WALK_SPEED + 1e-9
        assert not f.leader_moved


def test_change_is_quick_for_a_full_crew():
    f = Formation(8, 1.8)
    times = []
    for name in [*FORMATIONS, *FORMATIONS[::-1]] * 2:
        t0 = time.perf_counter()
        f.change(name, 240)
        times.append(time.perf_counter() - t0)
        _walk(f)
    assert np.median(times) < 0.04  # ~5 ms on a quiet machine; loose for a busy one


# -- separate --


def test_separate_parts_a_crafted_overlap_and_nothing_else():
    xz = layout("line", 8, 1.8)[:, :2]
    xz[1] = xz[0] + [0.3, 0.1]  # two dancers 0.32 m apart
    xz[5] = xz[3]  # two on one spot
    fix = separate(xz, 0.6)
    out = xz + fix
    assert _gaps(out).min() >= 0.6 - 1e-9
    # Symmetric and along the line between each pair, half the deficit each.
    assert np.allclose(fix.sum(axis=0), 0.0)
    d = xz[0] - xz[1]
    r = np.hypot(*d)
    assert np.allclose(fix[0], d / r * (0.6 - r) / 2, atol=1e-6)
    assert np.allclose(fix[1], -fix[0])
    assert np.hypot(*(fix[3] - fix[5])) == pytest.approx(0.6, abs=1e-6)
    # Everyone else stays where they are.
    assert np.all(fix[[2, 4, 6, 7]] == 0.0)


def test_separate_leaves_a_good_layout_alone():
    for name in FORMATIONS:
        xz = layout(name, 8, 1.4)[:, :2]
        assert np.all(separate(xz, 0.6) == 0.0)
    assert np.all(separate(np.zeros((1, 2)), 0.6) == 0.0)
    pair = np.array([[0.0, 0.0], [0.6, 0.0]])  # right at the gap: far enough
    assert np.all(separate(pair, 0.6) == 0.0)


def test_separate_eases_a_crowd_apart():
    rng = np.random.default_rng(5)
    for _ in range(50):
        xz = rng.uniform(-1.5, 1.5, (8, 2))
        before = _gaps(xz).min()
        after = _gaps(xz + separate(xz, 0.6)).min()
        assert after >= min(before, 0.6) and after > 0.5


def test_separate_is_cheap():
    xz = layout("line", 8, 1.8)[:, :2]
    xz[1] = xz[0] + [0.3, 0.0]
    for fix_needed in (False, True):
        pts = xz if fix_needed else layout("line", 8, 1.8)[:, :2]
        separate(pts, 0.6)
        times = []
        for _ in range(100):
            t0 = time.perf_counter()
            separate(pts, 0.6)
            times.append(time.perf_counter() - t0)
        assert np.median(times) < 0.002
