"""The guard side: when the engine re-seeds the dancer. A broken forecast (NaN, inf or
exploding values) is dropped at once (`broken`); a dancer who winds down, runs away or
goes wild is re-seeded on a bar line by `Reviver`, which reads the music's level against
the piece's (`MusicLevel`) so a breakdown may be danced calmly. The runner does the
re-seed (`MotionState.reseed`) and logs why (`RESEED_WHY`)."""

from __future__ import annotations

import numpy as np

EXPLODE = 1e3  # |value| beyond this in a motion vector is a broken prediction

# Why the guard re-seeded (Reviver.reason), for the log; "wound down" says for how long.
RESEED_WHY = {
    "wild": "went wild (too fast, or off the floor)",
    "drop": "was still calm when the music came back",
    "ran away": "ran away (faster than any captured dance keeps up)",
}


def broken(pred: np.ndarray) -> bool:
    """Whether a forecast is unusable: not finite, or beyond EXPLODE anywhere."""
    return not np.isfinite(pred).all() or float(np.abs(pred).max()) > EXPLODE


class MusicLevel:
    """How loud the music is now against how loud this piece has been: a 1-s mean of the
    input RMS over a reference that follows the louder parts (rises in half a second,
    falls over 30 s). About 1 in the body of a track, ~0.25 in a drumless breakdown, so
    the guard below tells a dancer who gave up from a dancer who calmed with the music.
    Scalar updates per hop: real-time safe."""

    def __init__(self, fps: float) -> None:
        self._fast = 1.0 - np.exp(-1.0 / fps)
        self._rise = 1.0 - np.exp(-1.0 / (0.5 * fps))
        self._fall = 1.0 - np.exp(-1.0 / (30.0 * fps))
        self.now = 0.0
        self.ref = 0.0

    def update(self, rms: float) -> float:
        if not np.isfinite(rms):
            return self.relative
        self.now += (rms - self.now) * self._fast
        k = self._rise if self.now > self.ref else self._fall
        self.ref += (self.now - self.ref) * k
        return self.relative

    @property
    def relative(self) -> float:
        return float(min(1.0, self.now / self.ref)) if self.ref > 1e-4 else 1.0


class Reviver:
    """The runtime guard against a dancer who winds down or goes wild (the second line of
    defence; the model is trained against both): when the motion's speed stays under
    `floor` for `bars` bars, or over `top` (a runaway: faster than any captured dance
    keeps up), a re-seed is due on the next bar line; when it is implausible
    (joints faster than `ceiling` m/s, or the pelvis outside `height` m) for half a
    second, at once. The engine re-seeds with a crossfade from the next named seed and
    counts it. The floor follows the music's level (MusicLevel): full from 0.75 of the
    piece's loud level, none at 0.35 and below, so a breakdown may be danced calmly. When
    the music comes back from such a quiet part (a drop) and the body moves under
    DROP_FLOOR times the floor, the re-seed is due on the next bar line at once: the drop
    is danced from its first bars, not after two bars of a dancer still in the breakdown."""

    QUIET, LOUD = 0.35, 0.75  # music level (relative) where the floor is none / full
    DROP_FLOOR = 2.0  # x floor: the speed a drop wants from its first bar

    def __init__(
        self,
        fps: float,
        floor: float = 0.25,
        bars: float = 2.0,
        ceiling: float = 4.0,
        height: tuple[float, float] = (0.25, 1.6),
        top: float = 2.5,
    ) -> None:
        self.fps, self.floor, self.bars = fps, floor, bars
        self.ceiling, self.height, self.top = ceiling, height, top
        self.low_frames = 0.0
        self.high_frames = 0.0  # ... over `top`
        self.wild_frames = 0.0
        self.due = False  # on the next bar line
        self.urgent = False  # at the next step
        self.count = 0
        self.wild = 0  # how many of the re-seeds were for implausible motion
        self.reason = ""  # why the last re-seed fired: "wild", "drop", "ran away", "wound down"
        self._runaway = False  # the due re-seed is a runaway's
        self._quiet = False  # the music has been quiet since it was last loud
        self._drop = False  # the due re-seed is a drop's

    @classmethod
    def loudness(cls, level: float) -> float:
        """0 at or under the QUIET music level, 1 from the LOUD one, linear between."""
        return min(1.0, max(0.0, (level - cls.QUIET) / (cls.LOUD - cls.QUIET)))

    def floor_at(self, level: float) -> float:
        """The speed floor for a music level (0..1 of the piece's loud level)."""
        return self.floor * self.loudness(level)

    def update(
        self, speed: float, bpm: float, frames: int, pelvis_y: float = 1.0, level: float = 1.0
    ) -> None:
        """After a model step that committed `frames` frames at `speed` (m/s), with the
        music at `level` (MusicLevel.relative)."""
        if self.floor <= 0:
            return
        # Leaky: a moment above the floor takes a moment off, it does not restart the
        # count (a dancer hovering just around the floor would otherwise never count).
        self.low_frames = (
            self.low_frames + frames
            if speed < self.floor_at(level)
            else max(0.0, self.low_frames - 2 * frames)
        )
        self.high_frames = (
            self.high_frames + frames
            if speed > self.top
            else max(0.0, self.high_frames - 2 * frames)
        )
        bar = 4 * 60.0 * self.fps / (bpm if bpm > 0 else 120.0)
        if self.low_frames >= self.bars * bar:
            self.due = True
        if self.high_frames >= self.bars * bar:
            self.due = self._runaway = True
        if level <= self.QUIET:
            self._quiet = True
        elif level >= 0.5 * (self.QUIET + self.LOUD) and self._quiet:  # on its way back
            self._quiet = False
            if speed < self.DROP_FLOOR * self.floor:
                self.due = self._drop = True
        lo, hi = self.height
        bad = speed > self.ceiling or not lo <= pelvis_y <= hi
        self.wild_frames = self.wild_frames + frames if bad else 0.0
        if self.wild_frames >= 0.5 * self.fps:
            self.urgent = True

    def fire(self, bar_line: bool) -> bool:
        """Whether to re-seed now (then the count goes up): urgent ones at once, a wound
        down dancer on a bar line."""
        if not (self.urgent or (self.due and bar_line)):
            return False
        self.reason = (
            "wild"
            if self.urgent
            else "drop"
            if self._drop
            else "ran away"
            if self._runaway
            else "wound down"
        )
        self.wild += self.urgent
        self.due = self.urgent = self._drop = self._runaway = False
        self.low_frames = self.wild_frames = self.high_frames = 0.0
        self.count += 1
        return True
