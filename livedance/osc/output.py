"""The engine's OSC output: fed by its tick (pose stream), its audio thread (events, as
they are found) and a 1 Hz status.

Stale events are dropped, as stale ticks are: after a stall (the process stopped, the
machine too busy) the audio thread catches up on the audio that waited, finding a
second's beats, onsets and levels in a few milliseconds. An event is stale when the
audio it comes from is more than STALE_S behind the wall clock, against the lag normal
for this show (the least lag seen; a lag that holds steady, as after audio the device
dropped, becomes the new normal within a window or two). Dropped events are counted
(`stale_events`) and logged at most every few seconds; they are not recorded either
(a take holds what was sent).

A crew: `/livedance/crew ,i N` (the dancers on stage) goes out before the first tick of a
crew and on every change of its size (as /livedance/tracking does: receivers and takes
learn it before the poses it applies to), and again after each status, for a receiver
that joins late. A solo show never sends it (its OSC is as before crews)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from livedance.engine.pose import Pose
from livedance.osc.sender import OscOut
from livedance.throttle import ThrottledLog

log = logging.getLogger(__name__)


class StaleClock:
    """How late the audio being analysed now is, against this show's normal lag. `lag`
    is wall seconds minus audio seconds delivered; the normal is the least lag seen,
    re-based to the least of a WINDOW over which the audio did not run ahead of the wall
    clock by more than half (the reader is not catching up: the lag is the new normal)."""

    WINDOW = 0.25

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.base: float | None = None
        self._win: tuple[float, float, float] | None = None  # (start, lag then, least lag)

    def late(self, audio_s: float) -> float:
        """Seconds the audio at `audio_s` (the source's position) is later than normal."""
        now = self.clock()
        lag = now - audio_s
        if self.base is None or lag < self.base:
            self.base = lag
        w = self._win
        if w is None:
            self._win = (now, lag, lag)
        else:
            start, lag0, least = w
            least = min(least, lag)
            if now - start >= self.WINDOW:
                if lag0 - lag < 0.5 * (now - start):  # not catching up: steady
                    self.base = least
                self._win = (now, lag, lag)
            else:
                self._win = (start, lag0, least)
        return lag - self.base


class OscOutput:
    STALE_S = 0.15  # an event this much later than normal is dropped (BT.1359: 90 ms is
    # already an unacceptable lag for visuals; past this it is a burst, not a beat)

    def __init__(self, osc: OscOut) -> None:
        self.osc = osc
        self.needs_euler = any(t.profile == "td" for t in osc.targets)
        self._last_status = 0.0
        self._ticks_at_status = 0
        self._tracking: bool | None = None
        self._crew = 0  # crew size last announced (0: none yet; a solo show announces none)
        self._source = None  # the engine's audio source, known from the first tick
        self.stale = StaleClock()
        self.stale_events = 0
        self._warn = ThrottledLog(log, interval=5.0)

    def event_now(self, address: str, types: str, args: tuple) -> None:
        """Called by the audio thread for beats, onsets and levels as they are found;
        stale ones (a stall's backlog being caught up) are dropped."""
        src = self._source
        if src is not None and getattr(src, "sample_rate", 0) > 0:
            late = self.stale.late(getattr(src, "position", 0) / src.sample_rate)
            if late > self.STALE_S:
                self.stale_events += 1
                self._warn(
                    "stale",
                    "OSC events: dropped stale ones (the audio analysed was %.2f s late: "
                    "a stall); %d dropped so far",
                    late,
                    self.stale_events,
                )
                return
        self.osc.send_event(address, types, args)

    def __call__(self, pose: Pose, engine) -> None:  # an Engine
        if self._source is None:
            self._source = engine.source
        tracking = not (pose.held or engine.controls.freeze)  # VMC's tracking flag
        if tracking != self._tracking:  # first pose and every change: receivers and takes
            self._tracking = tracking  # learn it before the pose it applies to
            self.osc.send_event("/livedance/tracking", "i", (int(tracking),))
        crew = len(pose.crew)
        if crew != self._crew and (crew or self._crew):  # a crew, or the end of one
            self._crew = crew
            self.osc.send_event("/livedance/crew", "i", (max(crew, 1),))
        self.osc.send_pose(pose, tracking)
        while engine.events:
            address, types, args = engine.events.popleft()
            self.osc.send_event(address, types, args)
        now = time.monotonic()
        if now - self._last_status >= 1.0:
            st = engine.stats
            fps = (
                (st.ticks - self._ticks_at_status) / (now - self._last_status)
                if self._last_status
                else 0.0
            )
            latency = engine.latency_frames() * 1000.0 / engine.fps
            ok = 1 if engine.motion.reseeds == 0 or engine.motion.steps > 0 else 0
            self.osc.send_event(
                "/livedance/status",
                "ffiiiii",
                (
                    fps,
                    latency,
                    st.dropped_ticks,
                    ok,
                    st.held_frames,
                    engine.stride_now(),
                    st.revivals,
                ),
            )
            if self._crew:
                self.osc.send_event("/livedance/crew", "i", (self._crew,))
            self._last_status, self._ticks_at_status = now, st.ticks
