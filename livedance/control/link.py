"""Ableton Link as the show's tempo and phase source (`[tempo] source = "link"`).

Link shares tempo, beat and phase between DJ software, Ableton Live, TouchDesigner,
Resolume and phones on the same network. This class joins the session
(LinkPython-extern, a wrapper of Ableton's Link SDK, GPL-2.0+) and offers the interface
the engine reads from an external tempo (`active`, `bpm`, `phase()`, `take_beats()`,
`beat_index`, `beat_in_bar`), so beat sync, `/livedance/beat` and the HUD follow the
session while the model still hears the audio.

A poller thread reads the session 100 times a second and leaves one snapshot tuple
(monotonic time, beat, tempo); the engine's threads only extrapolate from it, so the
audio path never calls into Link or waits on a lock. With no peer in the session the
source is inactive and the engine follows its audio tracker; peers joining and leaving,
or the session vanishing, are logged, never fatal. With `publish`, livedance leads the
session's tempo from its own tracker (and its tap tempo) instead of following.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

from livedance.errors import InputError
from livedance.resource import Closing

log = logging.getLogger(__name__)
POLL_S = 0.01
PUBLISH_TOLERANCE = 0.01  # publish the tracked tempo when it differs by more than 1 %


def _link_module():
    try:
        import link
    except ImportError:
        raise InputError(
            "[tempo] source = \"link\" needs LinkPython-extern: pip install 'livedance[link]'"
        ) from None
    return link


class LinkTempo(Closing):
    def __init__(
        self,
        quantum: int = 4,
        publish: bool = False,
        tracked_bpm: Callable[[], float] | None = None,
        start_bpm: float = 120.0,
        say: Callable[[str], None] | None = None,
    ) -> None:
        self.quantum = int(quantum)
        self.publish = publish
        self.tracked_bpm = tracked_bpm  # the audio tracker's tempo, for `publish`
        self.say = say or log.info
        self._link = _link_module().Link(float(start_bpm))
        self._snap: tuple[float, float, float] | None = None  # (monotonic s, beat, bpm)
        self.peers = 0
        self._emitted: int | None = None  # last whole beat handed to the engine
        self._beat_index = 0
        self._tap_bpm = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> LinkTempo:
        self._link.enabled = True
        self._thread = threading.Thread(target=self._poll, name="livedance-link", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._link.enabled = False

    # -- poller thread --
    def _poll(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                self._read()
            except Exception as exc:  # noqa: BLE001 - a Link hiccup degrades to the tracker, never stops
                self._snap = None
                log.warning("Link: %s; following the audio tracker", exc)

    def _read(self) -> None:
        lk = self._link
        peers = int(lk.numPeers())
        if peers != self.peers:
            if peers and not self.peers:
                self.say(f"Link: {peers} peer(s) in the session: beat sync follows Link")
            elif not peers:
                self.say("Link: no peers left: beat sync follows the audio tracker")
            self.peers = peers
        state = lk.captureAppSessionState()
        want = self._tap_bpm or (self.tracked_bpm() if self.tracked_bpm else 0.0)
        if self.publish and want > 0 and abs(want / state.tempo() - 1) > PUBLISH_TOLERANCE:
            state.setTempo(float(want), lk.clock().micros())
            lk.commitAppSessionState(state)
            state = lk.captureAppSessionState()
        now = time.monotonic()
        t = lk.clock().micros()
        self._snap = (now, float(state.beatAtTime(t, self.quantum)), float(state.tempo()))

    # -- read by the engine (any thread) --
    @property
    def active(self) -> bool:
        return self._snap is not None and (self.peers > 0 or self.publish)

    @property
    def bpm(self) -> float:
        snap = self._snap
        return snap[2] if snap else 0.0

    def _beat(self, now: float | None = None) -> float:
        snap = self._snap
        if snap is None:
            return 0.0
        t0, beat, bpm = snap
        now = time.monotonic() if now is None else now
        return beat + (now - t0) * bpm / 60.0

    def phase(self, now: float | None = None) -> float:
        return self._beat(now) % 1.0

    def take_beats(self, now: float | None = None) -> int:
        """Whole session beats since the last call (0 or 1 per engine hop)."""
        b = math.floor(self._beat(now))
        if self._emitted is None or not 0 <= b - self._emitted <= 4:
            self._emitted = b  # the first read, or the session's beat jumped: resync
            return 0
        new, self._emitted = b - self._emitted, b
        self._beat_index += new
        return new

    @property
    def beat_index(self) -> int:
        return self._beat_index

    @property
    def beat_in_bar(self) -> int:
        """1..quantum: the session's phase within its bar (Link's quantum)."""
        return int(math.floor(self._beat()) % self.quantum) + 1

    # -- what the show's controls send an external tempo --
    def tap(self, bpm: float, now: float | None = None) -> None:
        """Tap tempo in a Link session sets the session's tempo (as Link apps do)."""
        if 20.0 <= bpm <= 400.0:
            self._tap_bpm = bpm
            lk = self._link
            state = lk.captureAppSessionState()
            state.setTempo(float(bpm), lk.clock().micros())
            lk.commitAppSessionState(state)

    def release(self) -> None:
        self._tap_bpm = 0.0
