"""Crew formations (issue 33): where each dancer's stage origin stands and which way it
faces (`layout`), the walks from one formation to the next (`Formation`), and the last
line of defence that pushes apart two pelvises that still came too close (`separate`).

Stage coordinates: metres, y up, the floor is x-z. Yaw 0 faces +z (the audience); x is
the dancer's left. A place is (x, z, yaw); row i of every (n, 3) array is dancer i + 1,
and dancer 1 is the leader. Each dancer's own dance wanders within `leash` of its origin,
so two origins at least `min_gap + 2 * leash` apart keep their pelvises `min_gap` apart:
that clearance holds in every layout and at every tick of every walk."""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Iterator
from functools import lru_cache

import numpy as np

from livedance.config import FORMATIONS, MAX_DANCERS

log = logging.getLogger(__name__)

WALK_SPEED = 1.5  # m/s: a walking pace, the fastest an origin ever moves
V_HALF_ANGLE = math.radians(40.0)  # each wing of the v from the stage's depth axis
ARC_STEP_MAX = math.radians(40.0)  # the arc's angle between neighbours (seen from its centre)
ARC_SPAN_MAX = math.radians(120.0)  # and its whole span: wider crews bend less per dancer
FACING_GAP = 1.5  # the two facing lines stand this many spacings apart
CARRY_S = 1.0  # a velocity carried into a new walk dies out over at most this long
BREATH_MAX = 1.0  # breathing may spread the crew to at most twice its size
DETOUR_MAX = 2.0  # m: the widest a dancer steps aside from its straight walk
DETOUR_MARGIN = 0.02  # m: detours aim this much over the clearance
DETOUR_ROUNDS = 40  # rounds of pushing the pairs still too close apart
COARSE_TICKS = 48  # ticks of the coarse grid detours are first found on
ACTIVE_SLACK = 0.5  # m: detour rounds look at the pairs that come this near the clearance
_CARRIES = (1.0, 0.5, 0.0)  # tried in turn: the first that keeps the clearance is used


def layout(name: str, n: int, spacing: float) -> np.ndarray:
    """The places (n, 3) of formation `name` for n dancers, neighbours `spacing` apart (no
    two dancers closer), centred on the stage origin; row 0 is the leader's place.

    line: along x, facing the audience, the leader in the middle. arc: a stage arc, its
    ends toward the audience and its middle (the leader) upstage, everyone facing the
    arc's centre downstage. v: the leader at the point in front, the wings trailing back.
    circle: facing its centre, the leader upstage where the audience sees its face (two
    dancers: side by side across the stage, facing each other). facing: two lines along
    the stage's depth facing each other across it, so the audience sees both sides in
    profile (front and back lines would turn one line's backs to the audience); the
    leader at the front of the line on -x."""
    if name not in FORMATIONS:
        raise ValueError(f"formation {name!r}: expected one of {', '.join(FORMATIONS)}")
    if n < 1:
        raise ValueError(f"formation {name!r}: needs at least one dancer, not {n}")
    s = float(spacing)
    out = np.zeros((n, 3))
    if n == 1:
        return out  # one dancer stands centre stage, facing the audience, in every formation
    order = _centre_out(n)  # slot k -> index along the shape, the middle first
    j = np.arange(n) - (n - 1) / 2.0
    if name == "line":
        out[:, 0] = j * s
    elif name == "arc":
        step = min(ARC_STEP_MAX, ARC_SPAN_MAX / (n - 1))
        radius = s / (2.0 * math.sin(step / 2.0))  # neighbours' chord is the spacing
        theta = j * step
        out[:, 0] = radius * np.sin(theta)
        out[:, 1] = -radius * np.cos(theta)  # the arc's centre is at z = 0 (downstage)
        out[:, 2] = -theta  # each faces the centre
    elif name == "v":
        k = np.arange(n)
        depth = (k + 1) // 2  # the point, then a dancer on each wing per row
        side = np.where(k % 2 == 1, 1.0, -1.0)
        out[:, 0] = side * depth * s * math.sin(V_HALF_ANGLE)
        out[:, 1] = -depth * s * math.cos(V_HALF_ANGLE)
        order = np.arange(n)  # already in slot order: the point first
    elif name == "circle":
        radius = s / (2.0 * math.sin(math.pi / n))
        k = np.arange(n)
        ring = np.where(k % 2 == 1, (k + 1) // 2, -(k // 2))  # alternate round both ways
        start = math.pi / 2 if n == 2 else math.pi  # upstage; two: across the stage
        alpha = start + 2.0 * math.pi * ring / n
        out[:, 0] = radius * np.sin(alpha)
        out[:, 1] = radius * np.cos(alpha)
        out[:, 2] = alpha + math.pi
        order = np.arange(n)
    else:  # facing
        k = np.arange(n)
        side = np.where(k % 2 == 0, -1.0, 1.0)  # slot 0 (the leader) on -x, then across
        out[:, 0] = side * FACING_GAP * s / 2.0
        out[:, 1] = -(k // 2) * s  # the fronts of both lines level, opposite each other
        out[:, 2] = -side * math.pi / 2.0  # -x faces +x and +x faces -x
        order = np.arange(n)
    out = out[order]
    out[:, :2] -= out[:, :2].mean(axis=0)
    out[:, 2] = _wrap(out[:, 2])
    return out


class Formation:
    """The crew's places now, and the walks that take it from one formation to another.

    `change(name, frames)` plans a walk over about `frames` ticks (longer where a walking
    pace cannot cover the distance in time: `peak_speed` <= `walk_speed`) and each
    `tick()` takes one step of it: every origin eases from rest to rest (smootherstep:
    zero velocity and acceleration at both ends) and turns by the shortest angle. A
    change mid-walk starts from where the dancers are, their velocity carried on and
    dying out over a second (`carried`: the share kept, less where all of it would bring
    two too close).

    Who goes where: the leader keeps slot 0 (the prominent place: middle, point, front)
    and the others take the assignment with the least total travel among those where no
    two dancers' walks head into each other: every pair keeps (p_i - p_j) . (q_i - q_j)
    >= 0, so that along straight, equally eased walks it is never closer than 1/sqrt(2)
    of the nearer of its two end distances. The formation or its mirror image (x -> -x,
    `mirrored`), whichever needs less. Where no such assignment keeps the leader in slot
    0 (it would walk through the others), the least squared travel with the leader pinned
    all the same, the detours steering it round; where even that fails (formations
    packed right at the clearance), the least squared travel of all, leader included
    (`leader_moved`): every pair then agrees, since swapping two would cost more.

    Never through each other: where straight walks would bring two origins closer than
    `clearance` = `min_gap + 2 * leash` at some tick, that pair steps aside, away from each
    other at their closest (across their relative motion where they would meet head on),
    by a smooth detour d_i * sin(pi * a) (a the eased progress: zero at both ends, adding
    no velocity there), found in rounds over every tick. Where detours cannot do it, the
    whole crew breathes instead (`breathed`): every offset from its centroid scaled by
    1 + b * sin(pi * a), which stretches every pair alike; with agreeing pairs that always
    works (b <= sqrt(2) - 1). Deterministic.

    The spacing used is at least the clearance, so that the formations themselves keep
    it (with the config's smallest spacing, 1.4 m, and a 0.45 m leash it is 1.5 m).
    Brute-force assignment: n <= 8."""

    def __init__(
        self,
        n: int,
        spacing: float,
        fps: float = 60.0,
        min_gap: float = 0.6,
        leash: float = 0.45,
        name: str = "line",
        walk_speed: float = WALK_SPEED,
    ) -> None:
        if not 1 <= int(n) <= MAX_DANCERS:
            raise ValueError(f"a crew of {n}: expected 1 to {MAX_DANCERS} dancers")
        self.n, self.fps = int(n), float(fps)
        self.clearance = float(min_gap) + 2.0 * float(leash)
        self.spacing = max(float(spacing), self.clearance)
        self.walk_speed = float(walk_speed)
        self.name = name
        self._places = layout(name, self.n, self.spacing)
        self.slots = np.arange(self.n)  # dancer i stands (or walks to) slot slots[i]
        self.mirrored = False  # the formation stands (or will) as its mirror image
        self.leader_moved = False  # the latest walk could not keep the leader in slot 0
        self.peak_speed = 0.0  # m/s: the fastest any origin moves in the latest walk
        self.duration = 0  # ticks the latest walk takes
        self.carried = 0.0  # the share of the dancers' velocity the latest walk carried on
        self.breathed = False  # the latest walk kept clear by breathing, not detours
        self._path: np.ndarray | None = None  # (T + 1, n, 3) of the walk; row 0 its start
        self._k = 0

    @property
    def places(self) -> np.ndarray:
        """Every dancer's place now (n, 3): x, z, yaw."""
        return self._places.copy()

    @property
    def moving(self) -> bool:
        return self._path is not None

    def tick(self) -> np.ndarray:
        """One tick on: the places (n, 3) after it."""
        if self._path is not None:
            self._k += 1
            self._places = self._path[self._k].copy()
            self._places[:, 2] = _wrap(self._places[:, 2])
            if self._k >= len(self._path) - 1:
                self._path = None
        return self._places.copy()

    def change(self, name: str, frames: int) -> None:
        """Start walking to formation `name`, over about `frames` ticks, from where the
        dancers are now (mid-walk too), carrying on their velocity where that keeps the
        clearance."""
        target = layout(name, self.n, self.spacing)
        mirror = target * np.array([-1.0, 1.0, -1.0])
        start = self._places.copy()
        vel = self._velocity()
        carries = _CARRIES if np.abs(vel).max() > 1e-9 else (0.0,)
        ticks = max(int(frames), 1)
        for pinned, slots, mirrored in _assignments(start[:, :2], target[:, :2], mirror[:, :2]):
            goal = (mirror if mirrored else target)[slots]
            goal[:, 2] = start[:, 2] + _wrap(goal[:, 2] - start[:, 2])  # the shortest turn
            for carry in carries:
                for breathe in (False, True):
                    plan = self._plan(start, goal, vel * carry, ticks, breathe)
                    if plan is not None:
                        self.name, self.slots, self.mirrored = name, slots, mirrored
                        self.leader_moved, self.carried = not pinned, carry
                        self.breathed = breathe
                        self._path, self._k = plan, 0
                        self.duration = len(plan) - 1
                        self.peak_speed = _peak_speed(plan, self.fps)
                        if self.duration == 0:
                            self._path = None
                        return
        # Not reached (the least squared travel of all, from rest, breathing, always finds
        # a clear walk); were it, the crew carries on as it was rather than walk into
        # itself.
        log.warning("formation %r: no clear walk found; the crew stays as it is", name)

    def _velocity(self) -> np.ndarray:
        """Every dancer's velocity now (n, 3), per second, from the walk's ticks."""
        path, k = self._path, self._k
        if path is None:
            return np.zeros((self.n, 3))
        lo, hi = max(k - 1, 0), min(k + 1, len(path) - 1)
        return (path[hi] - path[lo]) * (self.fps / max(hi - lo, 1))

    def _plan(
        self, start: np.ndarray, goal: np.ndarray, vel: np.ndarray, ticks: int, breathe: bool
    ) -> np.ndarray | None:
        """The walk's ticks (T + 1, n, 3), T >= ticks, kept clear by detours or by the
        crew breathing; None where that does not keep the clearance."""
        if np.abs(goal - start).max() < 1e-12 and np.abs(vel).max() < 1e-12:
            return start[None].copy()  # already there, and still
        tau = min(ticks / self.fps, CARRY_S)
        detour = np.zeros((self.n, 2))
        fine = breathe  # breathing is found on every tick at once (it is cheap)
        for _ in range(12):
            t = np.arange(ticks + 1) / self.fps
            a = _smootherstep(t / t[-1])
            # The carried velocity dies out smoothly by tau: h(0) = 0, h'(0) = 1,
            # h(tau) = h'(tau) = 0.
            u = np.clip(t / tau, 0.0, 1.0)
            h = t * (1.0 - u) ** 2
            path = start[None] + a[:, None, None] * (goal - start)[None]
            path += h[:, None, None] * vel[None]
            bump = np.sin(np.pi * a)
            if breathe:
                xz = _breathe(path[:, :, :2], bump, self.clearance)
                if xz is None:
                    return None
                path[:, :, :2] = xz
            else:
                # Detours first on a coarse grid of ticks (cheap rounds, and enough to
                # size the walk's duration), then on every tick.
                if fine:
                    grid = np.arange(ticks + 1)
                else:
                    grid = np.linspace(0, ticks, COARSE_TICKS).round().astype(np.int64)
                    grid = np.unique(grid)
                found = _detours(path[grid, :, :2], bump[grid], self.clearance, detour)
                if found is None:
                    return None
                detour = found
                path[:, :, :2] += bump[:, None, None] * detour[None]
            peak = _peak_speed(path, self.fps)
            if peak > self.walk_speed * (1.0 + 1e-9):
                # Too fast: the same walk over more ticks (speed falls as 1/T; a carried
                # velocity does not, hence a few rounds).
                ticks = int(math.ceil(ticks * peak / self.walk_speed * 1.02)) + 1
                continue
            if fine:
                return path
            fine = True
        return None


def separate(xz: np.ndarray, min_gap: float, passes: int = 8) -> np.ndarray:
    """The correction (n, 2) to add to the pelvises' x, z (n, 2) so that no two stand
    closer than `min_gap`: each pair too close is pushed apart along the line between
    them, half each (the smallest move that parts one pair), a few passes for several
    at once (a dense crowd is eased apart, not always fully); zero when every pair is
    far enough apart."""
    p = np.asarray(xz, np.float64)
    n = len(p)
    if n < 2:
        return np.zeros_like(p)
    off, away = _pairs(n)
    want = float(min_gap) * (1.0 + 1e-9)  # a hair over: rounding never leaves one just under
    q = p
    for _ in range(passes):
        d = q[:, None, :] - q[None, :, :]  # (n, n, 2): from j to i
        r = np.sqrt((d * d).sum(axis=2))
        near = off & (r < min_gap)
        if not near.any():
            break
        # Two dancers on one spot part along x (the lower row to -x), deterministically.
        same = near & (r < 1e-12)
        unit = np.where(same[:, :, None], away, d / np.where(r > 1e-12, r, 1.0)[:, :, None])
        push = np.where(near, (want - r) / 2.0, 0.0)
        q = q + (push[:, :, None] * unit).sum(axis=1)
    return q - p


# -- helpers --


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def _smootherstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _centre_out(n: int) -> np.ndarray:
    """Indices 0..n-1 along a shape, the middle one first, then alternately +x and -x."""
    j = np.arange(n) - (n - 1) / 2.0
    return np.lexsort((-j, np.abs(j)))


def _min_gaps(xz: np.ndarray) -> np.ndarray:
    """The smallest pairwise distance at each tick of (T, n, 2)."""
    n = xz.shape[1]
    if n < 2:
        return np.full(len(xz), np.inf)
    i, j = np.triu_indices(n, 1)
    d = xz[:, i] - xz[:, j]
    return np.sqrt((d * d).sum(axis=2)).min(axis=1)


@lru_cache(maxsize=32)
def _permutations(n: int, pin_leader: bool) -> np.ndarray:
    """Every assignment of n dancers to n slots (M, n), the leader's fixed at 0 if pinned."""
    if pin_leader:
        rest = np.array(list(itertools.permutations(range(1, n))), np.int64).reshape(-1, n - 1)
        return np.concatenate([np.zeros((len(rest), 1), np.int64), rest], axis=1)
    return np.array(list(itertools.permutations(range(n))), np.int64).reshape(-1, n)


@lru_cache(maxsize=16)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    off = ~np.eye(n, dtype=bool)
    sign = np.sign(np.arange(n)[:, None] - np.arange(n)[None, :]).astype(np.float64)
    away = np.stack([sign, np.zeros_like(sign)], axis=2)
    return off, away


def _assignments(
    p: np.ndarray, target: np.ndarray, mirror: np.ndarray
) -> Iterator[tuple[bool, np.ndarray, bool]]:
    """(leader pinned, slot of each dancer (n,), mirrored) to try in turn, from places p
    (n, 2) to a formation's slots or its mirror image's (n, 2); each the least travel by
    brute force (n <= 8), the next tried only where the one before found no clear walk."""
    n = len(p)
    if n == 1:
        yield True, np.zeros(1, np.int64), False
        return
    found: list[tuple[float, np.ndarray, bool]] = []
    for mirrored, q in ((False, target), (True, mirror)):
        travel, slots = _agreeing(p, q)
        if slots is not None:
            found.append((travel, slots, mirrored))
    if found:
        # min() keeps the first of equals: the formation itself before its mirror image.
        _, slots, mirrored = min(found, key=lambda f: f[0])
        yield True, slots, mirrored
    rows = np.arange(n)
    for pin in (True, False):
        # The least squared travel. Unpinned, every pair then agrees (swapping any two
        # would cost more), so breathing always finds a clear walk.
        perms = _permutations(n, pin)
        best = []
        for mirrored, q in ((False, target), (True, mirror)):
            d2 = ((p[:, None, :] - q[None, :, :]) ** 2).sum(axis=2)
            sq = d2[rows, perms].sum(axis=1)
            k = int(np.argmin(sq))
            best.append((float(sq[k]), perms[k], mirrored))
        _, slots, mirrored = min(best, key=lambda f: f[0])
        yield pin, slots, mirrored


def _agreeing(p: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray | None]:
    """The least total travel (and its slots) from places p (n, 2) to slots q (n, 2), the
    leader in slot 0, among assignments where every pair agrees: (p_i - p_j) . (q_si -
    q_sj) >= 0. Built dancer by dancer, a partial assignment dropped as soon as one pair
    disagrees (vectorised over the partials; at most 5040 of them for n = 8)."""
    n = len(p)
    dp = p[:, None, :] - p[None, :, :]
    dq = q[:, None, :] - q[None, :, :]
    agree = np.einsum("ijc,abc->iajb", dp, dq) >= -1e-9  # [i, a, j, b]: i in a, j in b
    dist = np.hypot(p[:, None, 0] - q[None, :, 0], p[:, None, 1] - q[None, :, 1])
    part = np.zeros((1, 1), np.int64)  # the leader in slot 0
    cost = dist[:1, 0].copy()
    rows = np.arange(1)
    for k in range(1, n):
        ok = np.ones((len(part), n), bool)
        ok[rows[:, None], part] = False  # the slots taken
        for j in range(k):
            ok &= agree[j, part[:, j], k, :]
        m, slot = np.nonzero(ok)
        if not len(m):
            return math.inf, None
        part = np.concatenate([part[m], slot[:, None]], axis=1)
        cost = cost[m] + dist[k, slot]
        rows = np.arange(len(part))
    k = int(np.argmin(cost))
    return float(cost[k]), part[k]


def _detours(
    xz: np.ndarray, bump: np.ndarray, clearance: float, detour: np.ndarray
) -> np.ndarray | None:
    """Each dancer's sideways detour (n, 2), at its fullest mid-walk, so that the walks xz
    (T + 1, n, 2) plus bump (T + 1,) times it keep every pair `clearance` apart at every
    tick between the ends; from `detour` on; None where none up to DETOUR_MAX is found.

    Each round steps every pair still too close apart along one direction, by what its
    whole stretch of ticks too close asks for; where that fails (a stretch reaching an
    end can ask for too much), by what its closest tick asks for, in more, smaller
    rounds that let the other pairs' detours help."""
    if xz.shape[1] < 2 or len(xz) < 3:
        return detour
    for reach in (math.inf, 1.0):
        found = _detours_by(xz, bump, clearance, detour, reach)
        if found is not None:
            return found
    return None


def _detours_by(
    xz: np.ndarray, bump: np.ndarray, clearance: float, detour: np.ndarray, reach: float
) -> np.ndarray | None:
    n = xz.shape[1]
    want = clearance + DETOUR_MARGIN  # a little over: fewer rounds, and rounding stays clear
    i, j = np.triu_indices(n, 1)
    w = bump[1:-1]  # the ends are given (and clear)
    base = xz[1:-1, i] - xz[1:-1, j]  # (T - 1, pairs, 2) without detours
    detour = detour.copy()
    # Rounds look only at the pairs that come near (cheap); all are checked at the end.
    act = np.arange(len(i))
    check_all = True
    for _ in range(DETOUR_ROUNDS):
        d = base[:, act] + w[:, None, None] * (detour[i[act]] - detour[j[act]])[None]
        r2 = (d * d).sum(axis=2)
        k = r2.argmin(axis=0)
        r = np.sqrt(r2[k, np.arange(len(act))])
        if check_all:
            if (r >= clearance).all():
                return detour
            near = r < want + ACTIVE_SLACK
            act, d, k, r = act[near], d[:, near], k[near], r[near]
            check_all = False
        bad = r < clearance
        if not bad.any():
            # Clear among the near pairs: once more over all of them.
            act, check_all = np.arange(len(i)), True
            continue
        kb, pb, rb = k[bad], act[bad], r[bad]
        if (w[kb] <= 0.0).any():
            return None  # too close right at an end: no detour can help there
        col = np.nonzero(bad)[0]
        away = d[kb, col]
        # Two walks meeting head on: apart across the line of their relative motion.
        rel = base[np.minimum(kb + 1, len(w) - 1), pb] - base[np.maximum(kb - 1, 0), pb]
        across = np.stack([-rel[:, 1], rel[:, 0]], axis=1)
        across = np.where((np.abs(across).sum(axis=1) > 1e-12)[:, None], across, [1.0, 0.0])
        away = np.where((rb < 1e-6)[:, None], across, away)
        away /= np.hypot(away[:, 0], away[:, 1])[:, None]
        # How far apart along that direction the pair must step so that every tick of
        # its walk is clear: |d + w * s * away| >= aim, solved for s tick by tick (the
        # larger root), the most any tick asks for. The margin fades out toward the
        # ends, where a detour has little room to act (a walk from a place right at the
        # clearance would otherwise ask for a huge one).
        aim = clearance + DETOUR_MARGIN * np.minimum(w / 0.5, 1.0)
        dd = d[:, col]
        along = (dd * away[None]).sum(axis=2)  # (T - 1, bad)
        r2b = (dd * dd).sum(axis=2)
        short = r2b < (aim * aim)[:, None]
        # Only the stretch of ticks too close around the worst one: another stretch, near
        # an end, may ask for another direction (the next round's).
        run = np.cumsum(~short, axis=0)
        short &= run == run[kb, np.arange(len(kb))][None]
        root = np.sqrt(np.maximum(along * along - r2b + (aim * aim)[:, None], 0.0))
        need = np.where(short, (root - along) / np.where(w > 0, w, 1.0)[:, None], 0.0)
        at_worst = need[kb, np.arange(len(kb))]
        push = away * (np.minimum(need.max(axis=0), reach * at_worst) / 2.0)[:, None]
        np.add.at(detour, i[pb], push)
        np.add.at(detour, j[pb], -push)
        if np.hypot(detour[:, 0], detour[:, 1]).max() > DETOUR_MAX:
            return None
    return None


def _breathe(xz: np.ndarray, bump: np.ndarray, clearance: float) -> np.ndarray | None:
    """The walks xz (T + 1, n, 2) with every dancer's offset from the crew's centroid
    scaled by 1 + b * bump, the smallest b that keeps every pair `clearance` apart at every
    tick between the ends (scaling stretches every pair's distance alike); None where that
    would take b over BREATH_MAX."""
    centre = xz.mean(axis=1, keepdims=True)
    rel = xz - centre
    gap = _min_gaps(rel)
    short = gap < clearance
    short[0] = short[-1] = False  # the ends are given (and clear)
    if not short.any():
        return xz
    if (gap[short] <= 1e-9).any() or (bump[short] <= 0.0).any():
        return None
    b = float(((clearance * (1.0 + 1e-9) / gap[short] - 1.0) / bump[short]).max())
    if b > BREATH_MAX:
        return None
    return centre + (1.0 + b * bump)[:, None, None] * rel


def _peak_speed(path: np.ndarray, fps: float) -> float:
    """The fastest any origin of path (T + 1, n, 3) moves from one tick to the next (m/s)."""
    if len(path) < 2:
        return 0.0
    step = np.diff(path[:, :, :2], axis=0)
    return float(np.sqrt((step * step).sum(axis=2)).max()) * fps
