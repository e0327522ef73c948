"""An external tempo and phase source that overrides the audio beat tracker for what the
show reports (beat events, beat phase, BPM): MIDI clock (24 pulses per quarter note,
start/stop/continue) or tap tempo. The model's music features still come from the audio.

Message handlers run on the MIDI thread; the engine reads `bpm`, `phase()` and
`take_beats()` from its own threads. Only plain attribute writes are shared (no locks).
"""

from __future__ import annotations

import time
from collections import deque

PPQN = 24
CLOCK_TIMEOUT_S = 0.5  # no clock for this long: the override lapses (the DJ unplugged)


class ExternalTempo:
    def __init__(self) -> None:
        self.mode = ""  # "" (none: the audio tracker rules), "clock" or "tap"
        self.running = False
        self.bpm = 0.0
        self._ticks: deque = deque(maxlen=PPQN * 2 + 1)
        self._count = 0  # clock pulses since start
        self._last_tick = 0.0
        self._beat_t0 = 0.0  # tap: time of a beat
        self._beats_emitted = 0
        self._beat_count = 0

    # -- MIDI clock --
    def clock(self, msg_time: float | None = None) -> None:
        """One clock pulse; `msg_time` is its timestamp on the MIDI driver's clock (s),
        which gives the tempo; arrival time (monotonic) drives phase and timeout."""
        now = time.monotonic()
        self._ticks.append(now if msg_time is None else msg_time)
        self._last_tick = now
        if not self.running:
            return
        if self._count % PPQN == 0:
            self._beat_count += 1
        self._count += 1
        self.mode = "clock"
        if len(self._ticks) >= PPQN // 2:
            span = self._ticks[-1] - self._ticks[0]
            if span > 0:
                self.bpm = 60.0 * (len(self._ticks) - 1) / (PPQN * span)

    def start(self) -> None:
        self._count = 0
        self.running = True
        self.mode = "clock"

    def stop(self) -> None:
        self.running = False

    def cont(self) -> None:
        self.running = True
        self.mode = "clock"

    # -- tap tempo --
    def tap(self, bpm: float, now: float | None = None) -> None:
        if not 20.0 <= bpm <= 400.0:
            return
        self.bpm = bpm
        self._beat_t0 = time.monotonic() if now is None else now
        self.mode = "tap"
        self.running = True

    def release(self) -> None:
        """Back to the audio tracker."""
        self.mode = ""
        self.running = False

    # -- read by the engine --
    @property
    def active(self) -> bool:
        if self.mode == "clock":
            if time.monotonic() - self._last_tick > CLOCK_TIMEOUT_S:
                return False
            return self.running and self.bpm > 0
        return self.mode == "tap" and self.bpm > 0

    def phase(self, now: float | None = None) -> float:
        now = time.monotonic() if now is None else now
        if self.mode == "tap":
            period = 60.0 / self.bpm
            return ((now - self._beat_t0) / period) % 1.0
        c = self._count
        if c == 0:
            return 0.0
        frac = 0.0
        if self.bpm > 0:
            frac = min((now - self._last_tick) * self.bpm * PPQN / 60.0, 0.999)
        return (((c - 1) % PPQN) + frac) / PPQN

    def take_beats(self, now: float | None = None) -> int:
        """Beats since the last call (0 or 1 per engine hop); counts them."""
        if self.mode == "tap":
            now = time.monotonic() if now is None else now
            n = int((now - self._beat_t0) * self.bpm / 60.0)
            self._beat_count = n + 1
        new = self._beat_count - self._beats_emitted
        self._beats_emitted = self._beat_count
        return max(new, 0)

    @property
    def beat_index(self) -> int:
        return self._beats_emitted

    quantum = 4  # beats per bar: a MIDI clock or taps count bars from their start

    @property
    def beat_in_bar(self) -> int:
        return self._beats_emitted % self.quantum + 1
