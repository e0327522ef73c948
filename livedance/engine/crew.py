"""The crew: several dancers in one show ([crew] dancers > 1). One music window, one beat
clock and one stride for all; per dancer a motion state, a guard (Reviver), the pose
filters, a style, a seed, a vigour and an energy, and a place in the formation.

Roles ([crew] role, or live):
- unison: every dancer plays dancer 1's forecast (one model step), each at its place;
- canon: dancer K plays dancer 1's shown motion (K-1) x canon_beats beats later (one
  model step; the lag follows the tempo a tick at a time, never a jump);
- free: each dancer its own forecast, all stepped in one batched model run.

A role change hands each dancer over from the pose it shows to its new motion over
HANDOVER_S (the difference decays, as a forecast's takeover does); a dancer going free
starts from dancer 1's motion and is re-seeded with a crossfade, so it finds its own dance
within a bar. When even the longest stride no longer fits the crew's batched step (too
many free dancers for this machine), the crew falls back to unison and says so.

The formation (`engine.formation`) places each dancer's own dance, which its leash keeps
within [crew] stage_radius_m of its spot; the last step of every tick pushes any two
pelvises closer than MIN_GAP_M apart (`separate`)."""

from __future__ import annotations

import copy
import logging
import math
import time

import numpy as np

from livedance.config import FORMATIONS, ROLES, CrewConfig, DancerConfig
from livedance.engine.controls import Controls
from livedance.engine.filters import PoseFilters, filter_many
from livedance.engine.forecast import Forecast, MotionState
from livedance.engine.formation import Formation, separate
from livedance.engine.guard import Reviver
from livedance.engine.pose import Pose
from livedance.errors import ConfigError
from livedance.motion.rotations import matrix_to_euler, quaternion_to_matrix

log = logging.getLogger(__name__)

MIN_GAP_M = 0.6  # no two pelvises closer than this, ever
HANDOVER_S = 0.6  # a role change: the old motion decays into the new over this long
MAX_LAG_S = 30.0  # canon: the longest lag the shown-motion ring holds
RETRY_S = 30.0  # after a fall-back to unison: how often to see if free fits again
# Free dancers' vigour about the show's, in units of [crew] spread: dancer K asks for
# another vigour, so a model with several hypotheses picks another future for each.
SPREAD = (0.0, 1.0, -1.0, 2.0, -2.0, 0.5, -0.5, 1.5)


class Dancer:
    """One dancer's state: its motion (dancer 1's is the engine's), guard, filters and
    live settings (relative to the show's: "" = the show's style, vigour added, energy
    multiplied)."""

    def __init__(
        self,
        k: int,
        motion: MotionState,
        filters: PoseFilters,
        reviver: Reviver,
        cfg: DancerConfig,
        vigour: float,
    ) -> None:
        self.index = k
        self.motion = motion
        self.filters = filters
        self.reviver = reviver
        self.style = cfg.style
        self.seed_name = cfg.seed
        self.vigour = vigour
        self.variation = 0.0  # a follower's own phrase variation (dancer 1 has the show's)
        self.energy = cfg.energy
        self.reseed = False  # asked for (a control): re-seed on the next step
        self.revivals = 0
        self._from: np.ndarray | None = None  # the handover: (old - new) at its start
        self._left = 0  # ticks of the handover left
        self._last: np.ndarray | None = None  # the vector shown last (before filters)

    def handover(self, frames: int) -> None:
        """Start a handover from the vector shown last to whatever is shown next."""
        if self._last is not None:
            self._from = self._last.copy()
            self._left = frames

    def shown(self, vec: np.ndarray, total: int) -> tuple[np.ndarray, bool]:
        """The vector to show for `vec` (the dancer's motion now), the handover applied;
        and whether it is a blend (its rotations need projecting)."""
        blend = False
        if self._left > 0 and self._from is not None:
            if self._left == total:  # (the first tick: the difference to decay)
                self._from = self._from - vec
            w = self._left / total
            w = w * w * (3 - 2 * w)  # smoothstep: starts and ends at rest
            vec = vec + w * self._from
            self._left -= 1
            blend = True
        self._last = vec
        return vec, blend


class Crew:
    def __init__(self, eng, cfg: CrewConfig, seeds: dict[str, np.ndarray]) -> None:
        n = cfg.dancers
        self.n = n
        self.fps = eng.fps
        self.cfg = cfg
        self.runtime = eng.runtime
        self.seeds = seeds
        self.role = cfg.role
        self._role_shown = cfg.role  # what the tick plays (it starts a handover on change)
        # Followers step their own forecasts (model thread): set when the crew goes free,
        # after they took dancer 1's motion on (`_go_free`, counted in `_free_epoch`).
        self._stepping_free = cfg.role == "free"
        self._free_epoch = 0
        self._epoch_shown = 0
        self.fallbacks = 0
        self.fell_back_at: float | None = None  # (monotonic; None: never, or set by hand)
        self.formation = Formation(
            n, cfg.spacing_m, fps=eng.fps, min_gap=MIN_GAP_M, leash=cfg.stage_radius_m,
            name=cfg.formation,
        )  # fmt: skip
        self._formation_wanted: str | None = None
        self.formation_name = cfg.formation
        # A formation change is planned off the tick (it can take tens of ms): the tick
        # hands a copy of the formation to the model thread, which plans the walk; the
        # tick catches the plan up on the ticks since and takes it.
        self._to_plan: tuple[Formation, int, str] | None = None
        self._planned: tuple[Formation, int] | None = None
        self._plan_busy = False
        self._form_ticks = 0
        self.move_bars, self.canon_beats = cfg.move_bars, cfg.canon_beats
        tables = cfg.dancer  # [crew.dancer.K]: each dancer's own settings, else the show's

        def of(k: int) -> DancerConfig:
            return tables.get(str(k), DancerConfig())

        names = sorted(seeds)
        # The followers' own seeds, in turn: not dancer 1's (the same start, style and
        # music would dance the same dance).
        own = [n for n in names if not np.array_equal(seeds[n][-1], eng.motion.seed[-1])]
        own = own or names
        # Each dancer dances about its place: its root starts over it, its leash holds it
        # there (not wherever its seed began).
        eng.filters.leash.radius = cfg.stage_radius_m
        eng.filters.leash.origin = np.zeros(3, np.float32)
        eng.motion.recentre()
        self.dancers = [Dancer(1, eng.motion, eng.filters, eng.reviver, of(1), of(1).vigour)]
        for k in range(2, n + 1):
            d = of(k)
            name = d.seed or (own[(k - 2) % len(own)] if own else "")
            if name and name not in seeds:
                raise ConfigError(
                    f"[crew.dancer.{k}] seed: {name!r} is not one of {', '.join(names)}"
                )
            seed = seeds[name] if name else eng.motion.seed
            motion = MotionState(eng.runtime, seed, eng.motion.stride)
            motion.crossfade_frames = eng.motion.crossfade_frames
            motion.forecast_smoothing = eng.motion.forecast_smoothing
            filters = PoseFilters(eng.fps)
            filters.leash.radius = cfg.stage_radius_m
            filters.leash.origin = np.zeros(3, np.float32)
            motion.recentre()
            vigour = d.vigour + cfg.spread * SPREAD[k - 1]
            dancer = Dancer(k, motion, filters, Reviver(eng.fps), d, vigour)
            dancer.seed_name = name
            self.dancers.append(dancer)
        # Canon: dancer 1's shown vectors, one per tick, and each dancer's lag (ticks).
        self._ring = np.zeros((int(MAX_LAG_S * eng.fps), eng.motion.history.shape[1]), np.float32)
        self._ring_blend = np.zeros(len(self._ring), bool)  # (a blend needs projecting)
        self._ticks = 0
        self._vecs = np.empty((n, eng.motion.history.shape[1]), np.float32)
        self._bpm = 120.0  # the tempo the canon's lags and a walk's length follow
        self._lag = np.zeros(n, np.int64)
        if cfg.role == "canon":
            self.start_canon()

    # -- settings (checked where they are set; the show goes on after a refusal) --
    def dancer(self, k: int) -> Dancer:
        if not isinstance(k, int) or not 1 <= k <= self.n:
            raise ValueError(f"dancer {k!r}: this crew has dancers 1 to {self.n}")
        return self.dancers[k - 1]

    def set_role(self, role: str) -> None:
        if role not in ROLES:
            raise ValueError(f"crew role {role!r}: expected one of {', '.join(ROLES)}")
        self.role = role
        self.fell_back_at = None  # (asked for: no automatic return)

    def set_formation(self, name: str) -> None:
        if name not in FORMATIONS:
            raise ValueError(f"formation {name!r}: expected one of {', '.join(FORMATIONS)}")
        self._formation_wanted = name  # (the tick moves the crew: it owns the formation)

    def next_formation(self) -> str:
        i = FORMATIONS.index(self._formation_wanted or self.formation_name)
        name = FORMATIONS[(i + 1) % len(FORMATIONS)]
        self.set_formation(name)
        return name

    @property
    def free(self) -> bool:
        return self.role == "free"

    def fall_back(self, why: str) -> None:
        """Too many free dancers for the machine: one forecast for all (unison)."""
        if self.role == "free":
            self.role = "unison"
            self._stepping_free = False  # (on the model thread: from its next step)
            self.fallbacks += 1
            self.fell_back_at = time.monotonic()
            log.warning("crew of %d falls back to unison: %s", self.n, why)

    def may_go_free(self, single_ms: float, fits) -> bool:
        """After a fall-back (and the role not changed since), every RETRY_S: whether one
        dancer's recent step times the crew (a batched step costs at most that) fits a
        stride with room to spare (`fits(ms)`); if so the crew goes free again."""
        t = self.fell_back_at
        if t is None or self.role != "unison" or time.monotonic() - t < RETRY_S:
            return False
        self.fell_back_at = time.monotonic()
        if not fits(single_ms * self.n):
            return False
        self.role = "free"
        log.warning("crew of %d: the machine has room again, each dances its own", self.n)
        return True

    # -- the model step (model thread) --
    def predict(self, music: np.ndarray, start: int, style: str, vigour: float | None) -> list:
        """Every dancer's forecast from one batched run (free), or dancer 1's alone."""
        lead = self.dancers[0].motion
        if not self._stepping_free:
            return [lead.predict(music, start)]
        wins = [d.motion.prepare(start) for d in self.dancers]
        styles = [d.style or style for d in self.dancers] if self.runtime.styles else None
        vig = (
            [vigour + d.vigour + d.variation for d in self.dancers] if vigour is not None else None
        )
        preds = self.runtime.predict_many(np.stack(wins), music, styles, vig)
        return [d.motion.finish(p, w) for d, p, w in zip(self.dancers, preds, wins, strict=True)]

    def land(self, fcs: list[Forecast | None], shown_at: float, bpm: float, level: float) -> None:
        """Land the followers' forecasts (dancer 1's is the engine's) and update their
        guards."""
        for d, fc in zip(self.dancers[1:], fcs[1:], strict=False):
            if fc is not None:
                d.motion.land(fc, shown_at)
            m = d.motion
            d.reviver.update(m.speed, bpm, m.stride, m.pelvis_y, level)

    def new_phrase(self, span: float, rng: np.random.Generator, section: bool, show: float) -> None:
        """A phrase starts (model thread): each follower draws its own variation (offset
        in place of the show's `show`, so the dancers pick other futures from one
        another's) and, at a section change, starts its own next seed move."""
        names = sorted(self.seeds)
        for d in self.dancers[1:]:
            d.variation = float(rng.uniform(-span, span)) - show if span else 0.0
            if section and names and self._stepping_free:
                k = names.index(d.seed_name) + 1 if d.seed_name in names else d.index
                d.seed_name = names[k % len(names)]
                d.reseed = True

    def apply(self, bar_line: bool, stride: int) -> None:
        """Before a step (model thread): a formation change to plan, strides, re-seeds
        asked for, the guards."""
        if self.role == "free" and not self._stepping_free:
            self._go_free()
            self._stepping_free = True
        elif self.role != "free":
            self._stepping_free = False
        job, self._to_plan = self._to_plan, None
        if job is not None:
            snap, at, name = job
            snap.change(name, self._move_frames())
            self._planned = (snap, at)
        names = sorted(self.seeds)
        for d in self.dancers[1:]:
            d.motion.stride = stride
            if not self._stepping_free:
                continue
            if d.reseed:
                d.reseed = False
                d.motion.reseed(self.seeds.get(d.seed_name), crossfade=True)
            if d.reviver.fire(bar_line):
                seed = (
                    self.seeds[names[(d.reviver.count + d.index) % len(names)]] if names else None
                )
                d.motion.reseed(seed, crossfade=True)
                d.revivals += 1

    def _go_free(self) -> None:
        """Followers start from what dancer 1 dances now, then re-seed into their own."""
        lead = self.dancers[0].motion
        for d in self.dancers[1:]:
            d.motion.follow(lead)
            d.motion.reseed(self.seeds.get(d.seed_name), crossfade=True)
        self._free_epoch += 1

    # -- the tick (tick thread) --
    def poses(
        self,
        t: float,
        lead: tuple[np.ndarray, bool, bool],
        frame: int,
        c: Controls,
        want_euler: bool,
    ) -> Pose:
        """Every dancer's pose for motion time `t` (dancer 1's vector `lead` given), placed
        in the formation: dancer 1's Pose, the crew in its `crew`."""
        role = self.role
        if role == "free" and not self._stepping_free:
            role = self._role_shown  # (until the model thread has the followers free)
        total = max(int(HANDOVER_S * self.fps), 1)
        epoch = self._free_epoch
        if role != self._role_shown or epoch != self._epoch_shown:
            self._epoch_shown = epoch
            if role == "canon":
                self._lag[:] = 0  # (from unison: the lags grow from nothing, no jump)
            for d in self.dancers[1:]:
                d.handover(total)
            self._role_shown = role
        places = self._formation_tick()
        vec0 = lead[0]
        self._ring[self._ticks % len(self._ring)] = vec0
        self._ring_blend[self._ticks % len(self._ring)] = lead[2]
        self._ticks += 1
        if role == "canon":
            self._update_lags()
        vecs = self._vecs  # (filled and read within this tick)
        held_all, blend_any = [], False
        for i, d in enumerate(self.dancers):
            if i == 0:
                vec, held, blend = lead
            elif role == "free":
                vec, held, blend = d.motion.vector_at_time(t)
            elif role == "canon":
                vec, blend = self._ring_at(int(self._lag[i]))
                held = False
            else:
                vec, held, blend = vec0, lead[1], lead[2]
            vecs[i], handing = d.shown(vec, total)
            held_all.append(held)
            blend_any |= blend or handing
        energy = [c.energy * d.energy for d in self.dancers]
        filters = [d.filters for d in self.dancers]
        shown = filter_many(filters, vecs, frame, held_all, blend_any, c, want_euler, energy)
        out = [place(p, places[i]) for i, p in enumerate(shown)]
        self._separate(out)
        for i, p in enumerate(out):
            p.dancer = i + 1
        crew = tuple(out)
        for p in crew:
            p.crew = crew
        return crew[0]

    def _formation_tick(self) -> np.ndarray:
        """The places this tick: a change asked for goes to the model thread to plan; a
        plan that came back is caught up and taken."""
        planned, self._planned = self._planned, None
        if planned is not None:
            snap, at = planned
            for _ in range(self._form_ticks - at):
                snap.tick()
            self.formation = snap
            self._plan_busy = False
        wanted = self._formation_wanted
        if wanted is not None and not self._plan_busy:
            self._formation_wanted = None
            if wanted != self.formation_name:
                self._plan_busy = True
                self._to_plan = (copy.copy(self.formation), self._form_ticks, wanted)
                self.formation_name = wanted
        self._form_ticks += 1
        return self.formation.tick()

    def _move_frames(self) -> int:
        return int(round(self.move_bars * 4 * 60.0 / self._bpm * self.fps))

    def set_tempo(self, bpm: float) -> None:
        if bpm > 0 and math.isfinite(bpm):
            self._bpm = float(bpm)

    def _update_lags(self) -> None:
        """Each canon dancer's lag follows the tempo by at most a tick every 4 ticks."""
        beat = 60.0 / self._bpm * self.fps
        want = np.round(np.arange(self.n) * self.canon_beats * beat).astype(np.int64)
        want = np.minimum(want, len(self._ring) - 1)
        if self._ticks % 4 == 0:
            self._lag += np.sign(want - self._lag)

    def start_canon(self) -> None:
        """Lags at their tempo's values at once (the show starts in canon)."""
        beat = 60.0 / self._bpm * self.fps
        self._lag = np.round(np.arange(self.n) * self.canon_beats * beat).astype(np.int64)

    def _ring_at(self, lag: int) -> tuple[np.ndarray, bool]:
        """Dancer 1's vector shown `lag` ticks ago (the first one, before that), and
        whether it was a blend."""
        k = max(self._ticks - 1 - lag, 0) % len(self._ring)
        return self._ring[k], bool(self._ring_blend[k])

    @staticmethod
    def _separate(poses: list[Pose]) -> None:
        xz = np.array([p.trans[[0, 2]] for p in poses], np.float64)
        fix = separate(xz, MIN_GAP_M)
        if fix.any():
            for p, (dx, dz) in zip(poses, fix.astype(np.float32), strict=True):
                p.positions[:, 0] += dx
                p.positions[:, 2] += dz
                p.trans[0] += dx
                p.trans[2] += dz


def place(pose: Pose, where: np.ndarray) -> Pose:
    """The pose turned by yaw about its own stage origin and moved to (x, z): in place."""
    x, z, yaw = (float(v) for v in where)
    if x == 0.0 and z == 0.0 and yaw == 0.0:
        return pose
    cy, sy = math.cos(yaw), math.sin(yaw)
    r = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]], np.float32)
    t = np.array([x, 0.0, z], np.float32)
    pose.positions = pose.positions @ r.T + t
    pose.trans = pose.trans @ r.T + t
    if yaw != 0.0:
        h = 0.5 * yaw  # the root's rotation turned by the yaw: q_yaw * q_root (x y z w)
        qy = np.array([0.0, math.sin(h), 0.0, math.cos(h)], np.float32)
        q = pose.quats[0].copy()
        pose.quats = pose.quats.copy()
        pose.quats[0] = _qmul(qy, q)
        if pose.euler is not None:
            pose.euler = pose.euler.copy()
            pose.euler[0] = matrix_to_euler(quaternion_to_matrix(pose.quats[:1]), "xyz")[0]
    return pose


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        np.float32,
    )
