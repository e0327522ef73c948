"""The engine's threads and their wiring (the stages they run: engine/__init__.py).

Three threads in real time:
- audio: reads hops from the source (the master clock), runs the feature step, queues
  beat/onset/level events, and hands the music window to the model thread when the
  display is about to leave the committed motion;
- model: runs a step when handed a window; a slow step never blocks anything else;
- tick: every 1/fps s by the monotonic clock (drift-free schedule) takes the pose for
  "now" on the motion clock plus the look-ahead (input latency + user offset), holding
  the last pose if the forecast ran out, and hands it to the outputs.
Offline (`run_offline`) does the same work in one thread, hop by hop, as fast as possible.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from livedance.config import EngineConfig
from livedance.engine.clock import BeatSync, DisplayClock
from livedance.engine.controls import Controls
from livedance.engine.crew import Crew
from livedance.engine.filters import PoseFilters
from livedance.engine.forecast import Forecast, MotionState
from livedance.engine.guard import RESEED_WHY, MusicLevel, Reviver
from livedance.engine.pose import Pose
from livedance.engine.stride import OFFLINE_STRIDE, StrideTuner
from livedance.features.extractor import FeatureExtractor
from livedance.model.process import ModelUnavailable

log = logging.getLogger(__name__)


# The vigour asked of the model falls by this much from the music's loud level to its quiet
# one (Reviver.LOUD .. QUIET of MusicLevel): a breakdown is danced with the model's calmer
# futures, the drop with its livelier ones (for a model with a vigour input).
VIGOUR_SPAN = 3.0


# A model in its own process may have one core (its step's p95 fits the stride's time):
# on 2 cores the other is the show's. bench engine there: stride 4-5, 0 held; 6 at 1.25.
PROCESS_MARGIN = 1.0
PHRASE_WAIT_BARS = 2  # a due re-seed waits at most this many bar lines for a phrase start
AUDIO_PRIORITY = 5  # SCHED_FIFO level of the audio thread (the tick's is 10)


@dataclass
class Stats:
    ticks: int = 0
    dropped_ticks: int = 0  # ticks that came more than one period late
    held_frames: int = 0  # ticks with no forecast (pose held)
    model_overruns: int = 0  # steps that took longer than their stride's worth of time
    revivals: int = 0  # re-seeds by the low-energy guard
    phrases: int = 0  # phrase starts (the phrase tracker's, a forced one, or counted bars)
    sections: int = 0  # ... of them section changes
    section_reseeds: int = 0  # re-seeds at a section change ([engine] section_reseed)
    # the audio frame each phrase start was found at (two beats after its downbeat)
    phrase_frames: deque = field(default_factory=lambda: deque(maxlen=4096))
    step_errors: int = 0  # model steps that failed (re-seeded)
    model_unavailable: int = 0  # steps with the model's own process gone or restarting
    tick_intervals_ms: deque = field(default_factory=lambda: deque(maxlen=36000))
    step_ms: deque = field(default_factory=lambda: deque(maxlen=36000))
    # Audio frames from asking for each forecast to its landing (live): the show's own
    # timing, which an offline run can play with (`Engine.step_latency_draws`).
    land_frames: deque = field(default_factory=lambda: deque(maxlen=36000))
    step_strides: deque = field(default_factory=lambda: deque(maxlen=36000))  # (each landing's)
    beats: int = 0
    bars: int = 0  # downbeats


Output = Callable[[Pose, "Engine"], None]


def time_steps(runtime, history: np.ndarray, n: int = 5, batch: int = 1) -> list[float]:
    """Milliseconds of `n` model steps on this machine now (after one untimed warm-up);
    `batch` > 1: a crew's batched step for that many dancers."""
    cfg = runtime.config
    music = np.zeros((cfg.audio_frames, cfg.audio_dim), np.float32)
    many = np.repeat(history[None], batch, 0) if batch > 1 else None
    times = []
    for _ in range(n + 1):
        t0 = time.perf_counter()
        if many is not None:
            runtime.predict_many(many, music)
        else:
            runtime.predict(history, music)
        times.append((time.perf_counter() - t0) * 1000)
    return times[1:]


def live_stride(runtime, history: np.ndarray, lo: int, fps: float = 60.0) -> int:
    """The stride the self-tuning engine starts a show with on this machine (its warm-up):
    what offline runs that mean to play as live (bench dancer) use."""
    return StrideTuner(fps, runtime.config.n_pred, lo=lo).warmup(time_steps(runtime, history))


def _realtime_priority(level: int = 10):  # a restore function or None
    """Put the calling thread in SCHED_FIFO at `level` (Linux; needs CAP_SYS_NICE or an
    rtprio limit, as audio users usually have); returns how to undo it, or None if not
    allowed."""
    if not hasattr(os, "sched_setscheduler"):
        return None
    tid = threading.get_native_id()
    try:
        old = os.sched_getscheduler(tid), os.sched_getparam(tid)
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(level))
    except (OSError, AttributeError) as exc:
        log.debug("%s stays at normal priority: %s", threading.current_thread().name, exc)
        return None
    log.debug("%s runs SCHED_FIFO %d", threading.current_thread().name, level)

    def restore() -> None:
        try:
            os.sched_setscheduler(tid, old[0], old[1])
        except OSError:
            pass

    return restore


class Engine:
    def __init__(
        self,
        source,
        runtime,
        seed: np.ndarray,
        outputs: list[Output],
        fps: int = 60,
        stride: int = 0,
        input_latency_s: float | None = None,
        seeds: dict[str, np.ndarray] | None = None,
        stride_min: int = 1,
        tempo_range: tuple[float, float] = (70.0, 180.0),
    ) -> None:
        self.source = source
        self.runtime = runtime
        self.fps = fps
        cfg = runtime.config
        runtime.check_features(fps)
        self.ex = FeatureExtractor(
            source.sample_rate,
            fps,
            window_frames=cfg.audio_frames,
            tempo_min=tempo_range[0],
            tempo_max=tempo_range[1],
        )
        # A model in its own process does not share the show's interpreter: it may take
        # more of a core (margin PROCESS_MARGIN, not the tuner's 2) without the tick,
        # audio and window threads queueing behind it.
        margin = PROCESS_MARGIN if getattr(runtime, "own_process", False) else 2.0
        self.tuner = StrideTuner(fps, cfg.n_pred, lo=stride_min, margin=margin)
        self.motion = MotionState(runtime, seed, stride or OFFLINE_STRIDE)
        self.outputs = outputs
        self.controls = Controls(stride=stride)
        self._offline = False
        self.stats = Stats()
        self.events: deque = deque(maxlen=1000)  # (address, types, args) for the outputs
        self.input_latency_s = input_latency_s
        self.seeds = seeds or {}
        self.audio_taps: list = []  # tap.audio(hop, frame, features) per hop (recorder)
        self.tempo = None  # ExternalTempo (MIDI clock, tap tempo) or None
        self.filters = PoseFilters(fps)  # the pose side, in order (engine/filters.py)
        self.sync = BeatSync(fps)  # motion clock: plays the dance onto the beat
        self.reviver = Reviver(fps)  # re-seeds a dancer who winds down, on a bar line
        self.music_level = MusicLevel(fps)  # the music's level against the piece's (the guard)
        self._bar_line = False  # set by the audio thread on a downbeat, taken by the model
        # A phrase line (a phrase start the feature side's phrase tracker found, one beat
        # after its downbeat; every variation_bars bars while an external tempo rules):
        # the vigour's variation is drawn anew there and held through the phrase
        # (seeded); at a section change the dance is also re-seeded (`section_reseed`).
        self._phrase_line = False
        self._section_line = False
        self._bars_seen = 0
        self._due_bars = 0  # bar lines a due re-seed has waited for a phrase start
        self.phrase_changes = EngineConfig.phrase_changes  # every, every_other, sections
        self.section_reseed = EngineConfig.section_reseed
        self.variation = 0.0  # the phrase's, added to the vigour asked
        self.variation_span = EngineConfig.variation  # drawn within +-this (0: off)
        self.variation_bars = EngineConfig.variation_bars  # (the phrase tracker's too)
        self._variation_rng = np.random.default_rng(0)
        self.mtime = -1.0  # motion time of the current audio frame
        self.motion_frame = -1
        self.tick_spin_s = 0.0015  # wait the last 1.5 ms of each tick period awake
        self.tick_priority = True  # try a real-time scheduling class for the tick thread
        self.audio_frame = -1
        # Offline: a step's forecast lands this many audio frames after it was asked for,
        # as a live step lands after its compute time (0: at once).
        self.step_latency_frames = 0
        # ... or, when set, each step's latency (frames) drawn from these: a live run's
        # own `stats.land_frames`, so offline plays that run's spread of step times, not
        # only its median (seeded: offline stays deterministic).
        self.step_latency_draws: np.ndarray | None = None
        self._latency_rng = np.random.default_rng(0)
        self._draws_lead: tuple[np.ndarray | None, int] = (None, 0)  # (draws, their lead)
        # Offline, with auto stride: the stride of each step in turn (a live run's
        # `stats.step_strides`: the tuner's choices), the last kept once they run out.
        self.stride_plan: np.ndarray | None = None
        self._lead = 1  # live: audio frames a step takes to land (`lead_frames`)
        self.display_t = -1.0  # the motion time the display showed last (tick thread)
        self.display = DisplayClock()  # what the tick shows of the motion clock
        self._handoff: tuple[np.ndarray, int, int] | None = None  # (music, start, asked at)
        self._pending: tuple[list[Forecast | None], int] | None = None  # offline: (forecasts, hop)
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._want_euler = False
        self._event_sinks: list = []
        self.thread_ids: dict[str, int] = {}  # native thread id of each engine thread (live)
        self.crew: Crew | None = None  # the dancers, when [crew] dancers > 1

    def _prepare(self) -> None:
        # Decided once per run, not on every tick: does any output need Euler angles?
        self._want_euler = any(getattr(o, "needs_euler", False) for o in self.outputs) or any(
            getattr(t, "needs_euler", False) for t in self.audio_taps
        )
        # Outputs that take events the moment the audio thread finds them (a beat or onset
        # then leaves within the hop that holds it, not at the next tick: up to a frame
        # less latency). The rest get them from `events` on the tick.
        self._event_sinks = [o.event_now for o in self.outputs if hasattr(o, "event_now")]

    # -- shared steps --
    def _audio_step(self, hop: np.ndarray) -> None:
        ex = self.ex
        ex.process(hop)
        a = ex.info.index
        for tap in self.audio_taps:
            tap.audio(hop, a, ex.frame)
        ext = self.tempo
        beat = None  # (count, bpm, beat in bar, downbeat, beats per bar) of a beat now
        if ext is not None and ext.active:  # MIDI clock, taps, Link override the tracker
            if ext.take_beats():
                pos = ext.beat_in_bar
                beat = (ext.beat_index, ext.bpm, pos, pos == 1, ext.quantum)
        elif ex.beat.beat:
            st = ex.beat
            beat = (st.beat_index, st.bpm, st.beat_in_bar, st.downbeat, st.bar_beats)
        if beat is not None:
            count, bpm, pos, down, per_bar = beat
            self.stats.beats += 1
            self._event(("/livedance/beat", "ifi", (count, bpm, pos)))
            if down:
                self.stats.bars += 1
                self._event(("/livedance/bar", "ii", (self.stats.bars, per_bar)))
            # A bar line: the downbeat once the bar is known, every 4th beat until then.
            bar = down if pos else count % 4 == 0
            if self.reviver.due and bar:
                # A due re-seed lands on the bar a phrase starts on, where one is near
                # (the phrase count ends here), else after PHRASE_WAIT_BARS bar lines.
                self._due_bars += 1
                phrases = ex.phrases
                ends = phrases.bar_in_phrase >= phrases.phrase_bars
                if self._due_bars > PHRASE_WAIT_BARS or ends:
                    self._bar_line = True
            if bar:
                self._bars_seen += 1
                if self.controls.next_phrase:  # forced (a pad): on this downbeat
                    self.controls.next_phrase = False
                    self._phrase_start(False, 1.0, forced=True)
                elif ext is not None and ext.active:  # no audio phrases: count the bars
                    if self._bars_seen % max(1, self.variation_bars) == 0:
                        self._phrase_start(False, 0.5)
        ph = ex.info.phrase
        if ph is not None and not (ext is not None and ext.active):
            self._phrase_start(ph.section, ph.confidence)
        if ex.info.onset:
            self._event(("/livedance/onset", "f", (ex.frame[0],)))
        self._event(("/livedance/audio/rms", "f", (ex.info.rms,)))
        self.music_level.update(ex.info.rms)
        self.mtime = self.sync.advance(self.beat_phase(), self.bpm(), self.beat_count())
        if self.crew is not None:
            self.crew.set_tempo(self.bpm())
        self.motion_frame = int(np.floor(self.mtime))
        self.audio_frame = a

    @property
    def variation_bars(self) -> int:
        """Bars in a phrase: what the phrase tracker counts, and the bars counted alone
        while an external tempo rules."""
        return self.ex.phrases.phrase_bars

    @variation_bars.setter
    def variation_bars(self, n: int) -> None:
        self.ex.phrases.phrase_bars = max(1, int(n))

    def _phrase_start(self, section: bool, confidence: float, forced: bool = False) -> None:
        """A phrase starts (audio thread): say so, and mark what changes with it."""
        st = self.stats
        st.phrases += 1
        st.sections += int(section)
        st.phrase_frames.append(self.ex.info.index)
        length = max(1, self.variation_bars)
        self._event(("/livedance/phrase", "iiif", (st.bars, length, int(section), confidence)))
        mode = self.phrase_changes
        if forced or section or mode == "every" or (mode == "every_other" and st.phrases % 2 == 1):
            self._phrase_line = True
        if section and self.section_reseed:
            self._section_line = True

    def _event(self, ev: tuple) -> None:
        if self._event_sinks:
            for sink in self._event_sinks:
                sink(*ev)
        else:
            self.events.append(ev)

    def stride_now(self) -> int:
        """The stride in use: the controls' (1..n_pred), or the tuner's when they say 0
        (auto); offline runs are deterministic, so auto is a fixed stride there."""
        c = self.controls.stride
        if c:
            return c
        if not self._offline:
            return self.tuner.stride
        plan = self.stride_plan
        if plan is not None and len(plan):
            return int(plan[min(self.motion.steps, len(plan) - 1)])
        return OFFLINE_STRIDE

    def strained(self) -> bool:
        """Whether the self-tuning stride has run out of room (even the longest stride no
        longer fits). The window's frame budget reads it beside the held-frame and
        overrun counts (an overrun is a step longer than its stride's time)."""
        return self.controls.stride == 0 and not self._offline and self.tuner.strained()

    def _warmup(self) -> None:
        """Time a few steps before the show: the self-tuning stride starts from them."""
        crew = self.crew
        batch = crew.n if crew is not None and crew.free else 1
        times = time_steps(self.runtime, self.motion.history, batch=batch)
        self.motion.stride = self.tuner.warmup(times)
        log.info("model step %.1f ms here: stride %d", float(np.median(times)), self.tuner.stride)
        if crew is not None and batch > 1 and self.tuner.over_budget():
            crew.fall_back(f"a step for {batch} dancers takes {np.median(times):.0f} ms here")
            self.tuner.times.clear()  # (the crew's step times are not the one dancer's)
            self._warmup()

    def _apply_controls(self) -> None:
        c = self.controls
        self.sync.groove = c.groove
        if self.runtime.vigour is not None:
            v = self.vigour_now()
            if abs(v - self.runtime.vigour) > 1e-3:
                self.runtime.set_vigour(v)  # the next step asks for it
        self.motion.stride = self.stride_now()
        if c.style and c.style != self.runtime.style:
            try:
                self.runtime.set_style(c.style)  # the next step crossfades into it
            except Exception as exc:  # noqa: BLE001 - validated before; never stop the show
                log.warning("style %r ignored: %s", c.style, exc)
                c.style = self.runtime.style or ""
        if c.reseed:
            c.reseed = False
            seed = self.seeds.get(c.seed_name) if c.seed_name else None
            self.motion.reseed(seed, crossfade=True)
        bar_line, self._bar_line = self._bar_line, False
        if bar_line:
            self._due_bars = 0
        phrase, self._phrase_line = self._phrase_line, False
        section, self._section_line = self._section_line, False
        if phrase:
            span = self.variation_span
            self.variation = float(self._variation_rng.uniform(-span, span)) if span else 0.0
            if self.crew is not None:
                self.crew.new_phrase(span, self._variation_rng, section, self.variation)
        if section and not self.reviver.due:  # a new section: new material, crossfaded
            names = sorted(self.seeds)
            self.stats.section_reseeds += 1
            if names:
                k = (self.reviver.count + self.stats.section_reseeds) % len(names)
                self.motion.reseed(self.seeds[names[k]], crossfade=True)
        if self.reviver.fire(bar_line):
            names = sorted(self.seeds)
            seed = self.seeds[names[self.reviver.count % len(names)]] if names else None
            self.motion.reseed(seed, crossfade=True)
            self.stats.revivals += 1
            log.info(
                "re-seeded: the dance %s",
                RESEED_WHY.get(self.reviver.reason, f"wound down for {self.reviver.bars:g} bars"),
            )
        if self.crew is not None:
            self.crew.apply(bar_line, self.motion.stride)

    def vigour_now(self) -> float:
        """The vigour asked of the model now: the control, lowered by up to VIGOUR_SPAN as
        the music quietens (the music's level from the guard's loud level to its quiet
        one), so the dance follows the music's energy through the model's own futures,
        plus the phrase's variation (another of its futures for each phrase)."""
        w = Reviver.loudness(self.music_level.relative)
        return self.controls.vigour - VIGOUR_SPAN * (1.0 - w) + self.variation

    def beat_phase(self) -> float:
        ext = self.tempo
        if ext is not None and ext.active:
            return float(ext.phase())
        return float(self.ex.beat.phase)

    def beat_in_bar(self) -> tuple[int, int]:
        """(beat of the bar 1..n or 0 while unknown, beats per bar)."""
        ext = self.tempo
        if ext is not None and ext.active:
            return int(ext.beat_in_bar), int(ext.quantum)
        st = self.ex.beat
        return int(st.beat_in_bar), int(st.bar_beats)

    def beat_count(self) -> int:
        ext = self.tempo
        if ext is not None and ext.active:
            return int(ext.beat_index)
        return int(self.ex.beat.beat_index)

    def bpm(self) -> float:
        ext = self.tempo
        if ext is not None and ext.active:
            return float(ext.bpm)
        return float(self.ex.beat.bpm)

    def latency_frames(self) -> int:
        """Latency compensation in frames: the input latency (given, or what the source
        measured once open) plus the user's signed offset."""
        measured = self.input_latency_s
        if measured is None:
            measured = float(getattr(self.source, "latency_s", 0.0))
        ms = measured * 1000 + self.controls.latency_offset_ms
        return int(round(ms * self.fps / 1000))

    def pose_now(self) -> Pose:
        """The pose the tick shows now: the motion clock's time (beat sync, look-ahead),
        made smooth by the display clock, read off the timeline, then the pose filters."""
        lat = self.latency_frames()
        f = max(self.audio_frame + lat, 0)  # ticks before the first hop: frame 0, never -1
        pose = self.filters.frozen(self.controls)
        if pose is None:
            t = self.display.show(self.sync.ahead(lat), self.sync.step, exact=self._offline)
            self.display_t = t
            vec, held, blend = self.motion.vector_at_time(t)
            if held and self.motion.steps:  # (before the first forecast lands, the seed stands)
                self.stats.held_frames += 1
            if self.crew is not None:
                pose = self.crew.poses(t, (vec, held, blend), f, self.controls, self._want_euler)
            else:
                pose = self.filters(vec, f, held, blend, self.controls, self._want_euler)
        seconds, phase = pose.frame / self.fps, self.beat_phase()
        for p in pose.dancers:
            p.seconds, p.phase = seconds, phase
        return pose

    def smoothing_lag_ms(self) -> float:
        """The latency the smoothing adds at most (0 when off)."""
        c = self.controls
        return 1000.0 / (2 * np.pi * c.smoothing_min_cutoff) if c.smoothing else 0.0

    def _emit(self, pose: Pose) -> None:
        for out in self.outputs:
            try:
                out(pose, self)
            except Exception:  # an output failing must not stop the show
                log.exception("output %r failed", out)

    def lead_frames(self) -> int:
        """Audio frames from asking the model for a forecast to its landing: offline the
        step latency it plays with, live the recent steps' time (p95), and a frame of
        margin (the clock's rate changes meanwhile)."""
        if self._offline:
            draws = self.step_latency_draws
            if draws is not None and len(draws):  # (as live: the p95 of the steps' times)
                if self._draws_lead[0] is not draws:  # (once per set of draws, not per hop)
                    self._draws_lead = (draws, int(np.ceil(np.percentile(draws, 95))) + 1)
                return self._draws_lead[1]
            return self.step_latency_frames + 1 if self.step_latency_frames > 0 else 0
        return self._lead  # (updated after each step, not on every hop of the audio thread)

    def lands_at(self) -> float:
        """The motion time the display will have reached when a forecast asked for now
        lands (the look-ahead of the display plus the step's latency, at the clock's
        rate): the model is asked early enough that the forecast is there in time."""
        return self.sync.ahead(self.latency_frames() + self.lead_frames())

    def _predict_step(self, window: np.ndarray, start: int) -> list[Forecast | None]:
        """The step's forecasts: dancer 1's, then (a free crew) every other dancer's."""
        t0 = time.perf_counter()
        fc: list[Forecast | None] = [None]
        try:
            crew = self.crew
            if crew is None:
                fc = [self.motion.predict(window, start)]
            else:
                fc = crew.predict(window, start, self.controls.style, self.runtime.vigour)
        except ModelUnavailable:  # (its own process is restarting: hold, nothing is wrong)
            self.stats.model_unavailable += 1
        except Exception as exc:  # noqa: BLE001 - a failing step degrades, never stops
            self._step_failed(exc)
        dt = time.perf_counter() - t0
        self.stats.step_ms.append(dt * 1000)
        if not self._offline:
            self.tuner.update(dt * 1000)
            p95 = float(np.percentile(self.tuner.times, 95))
            self._lead = int(np.ceil(p95 * self.fps / 1000.0)) + 1
        if dt > self.motion.stride / self.fps:
            self.stats.model_overruns += 1
        crew = self.crew
        if crew is not None and crew.free and not self._offline and self.tuner.over_budget():
            crew.fall_back(f"a step for {crew.n} dancers takes {dt * 1000:.0f} ms here")
            self.tuner.times.clear()  # (the crew's step times are not the one dancer's)
        elif crew is not None and not self._offline and len(self.tuner.times) >= 10:
            p95 = float(np.percentile(self.tuner.times, 95))
            n_pred = self.runtime.config.n_pred
            if crew.may_go_free(p95, lambda ms: self.tuner.affordable(ms) <= 0.75 * n_pred):
                self.tuner.times.clear()  # (from now on the crew's steps are timed)
        return fc

    def _land_step(self, fc: list[Forecast | None], shown_at: float) -> None:
        try:
            if fc[0] is not None:
                self.motion.land(fc[0], shown_at)
            if self.crew is not None:
                self.crew.land(fc, shown_at, self.bpm(), self.music_level.relative)
            self.sync.update_beats(self.motion)
            self.reviver.update(
                self.motion.speed,
                self.bpm(),
                self.motion.stride,
                self.motion.pelvis_y,
                self.music_level.relative,
            )
        except Exception as exc:  # noqa: BLE001 - a failing step degrades, never stops
            self._step_failed(exc)

    def _step_failed(self, exc: Exception) -> None:
        self.stats.step_errors += 1
        if self.stats.step_errors == 1 or self.stats.step_errors % 600 == 0:
            n = self.stats.step_errors
            log.warning("model step failed (%d so far): %s; re-seeding", n, exc)
        self.motion.reseed()

    # -- offline: one thread, as fast as possible, deterministic --
    def run_offline(self, max_frames: int | None = None) -> int:
        hop = self.ex.hop
        n = 0
        self._offline = True
        self._prepare()
        with self.source:
            while max_frames is None or n < max_frames:
                block = self.source.read(hop)
                if block is None:
                    break
                self._audio_step(block)
                self._apply_controls()
                self._offline_step(n)
                self.stats.ticks += 1
                self._emit(self.pose_now())
                n += 1
        return n

    def _offline_step(self, hop: int) -> None:
        """A forecast asked for at hop h lands at hop h + step_latency_frames, with the
        display where it is then: the show's timing, deterministically."""
        if self._pending is not None and hop >= self._pending[1]:
            fc, self._pending = self._pending[0], None
            self._land_step(fc, self.sync.ahead(self.latency_frames()))
        if self._pending is not None:
            return
        at = self.lands_at()
        if not self.motion.needs_step(at):  # one try per hop
            return
        fc = self._predict_step(self.ex.window.view(), self.motion.start_for(at))
        latency = self.step_latency_frames
        draws = self.step_latency_draws
        if draws is not None and len(draws):
            latency = int(draws[self._latency_rng.integers(len(draws))])
        if latency <= 0:
            self._land_step(fc, self.sync.ahead(self.latency_frames()))
        else:
            self._pending = (fc, hop + latency)

    # -- real time: three threads --
    def run(self, duration: float | None = None) -> None:
        self._offline = False
        self._prepare()
        if self.controls.stride == 0:
            self._warmup()
        # Hand the interpreter lock over within 1 ms (default 5 ms) so the tick thread is
        # not kept waiting behind the model or audio thread's Python work.
        old_switch = sys.getswitchinterval()
        sys.setswitchinterval(min(old_switch, 0.001))
        threads = [
            threading.Thread(target=self._audio_loop, name="livedance-audio", daemon=True),
            threading.Thread(target=self._model_loop, name="livedance-model", daemon=True),
        ]
        with self.source:
            for t in threads:
                t.start()
            try:
                self._tick_loop(duration)
            finally:
                self._stop.set()
                self._wake.set()
                for t in threads:
                    t.join(timeout=5)
                sys.setswitchinterval(old_switch)

    def stop(self) -> None:
        self._stop.set()

    def _audio_loop(self) -> None:
        self.thread_ids["audio"] = threading.get_native_id()
        # The audio thread is the master clock: it also runs real-time (below the tick),
        # so neither the model's process nor anything else on the machine starves it.
        # (Not a source read as fast as possible: a real-time thread that never waits
        # would starve the machine.)
        paced = getattr(self.source, "realtime", True)
        restore = _realtime_priority(AUDIO_PRIORITY) if self.tick_priority and paced else None
        try:
            self._audio_steps()
        finally:
            if restore is not None:
                restore()

    def _audio_steps(self) -> None:
        hop = self.ex.hop
        while not self._stop.is_set():
            block = self.source.read(hop, timeout=1.0)
            if block is None:
                self._stop.set()
                break
            self._audio_step(block)
            if self._handoff is None:
                at = self.lands_at()
                if self.motion.needs_step(at):
                    window = self.ex.window.view().copy()
                    self._handoff = (window, self.motion.start_for(at), self.audio_frame)
                    self._wake.set()

    def _model_loop(self) -> None:
        self.thread_ids["model"] = threading.get_native_id()
        while not self._stop.is_set():
            self._wake.wait(timeout=0.5)
            self._wake.clear()
            handoff = self._handoff
            if handoff is None:
                continue
            self._apply_controls()
            window, start, asked = handoff
            fc = self._predict_step(window, start)  # (never before the committed frame)
            # It lands with the display where the tick last put it (the tick reads on
            # from there: the takeover starts at the first frame not yet shown).
            self._land_step(fc, self.display_t)
            self.stats.land_frames.append(self.audio_frame - asked)
            self.stats.step_strides.append(self.motion.stride)
            self._handoff = None

    def _tick_loop(self, duration: float | None) -> None:
        self.thread_ids["tick"] = threading.get_native_id()
        period = 1.0 / self.fps
        restore = _realtime_priority() if self.tick_priority else None
        try:
            self._tick_schedule(duration, period)
        finally:
            if restore is not None:
                restore()

    def _tick_schedule(self, duration: float | None, period: float) -> None:
        start = time.monotonic()
        k = 0
        last = None
        spin = self.tick_spin_s
        while not self._stop.is_set():
            k += 1
            target = start + k * period
            now = time.monotonic()
            if target - spin > now:
                time.sleep(target - spin - now)
            # The last stretch is waited out awake: the OS wakes a sleeper up to a
            # millisecond or more late, a spin does not.
            while time.monotonic() < target:
                pass
            now = time.monotonic()
            if now - target > period:  # late by more than a frame: skip ahead, count it
                missed = int((now - target) / period)
                self.stats.dropped_ticks += missed
                k += missed
            if last is not None:
                self.stats.tick_intervals_ms.append((now - last) * 1000)
            last = now
            self.stats.ticks += 1
            self._emit(self.pose_now())
            if duration is not None and now - start >= duration:
                break
