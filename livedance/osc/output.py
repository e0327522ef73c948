"""The engine's OSC output: fed by its tick (pose stream), its audio thread (events, as
they are found) and a 1 Hz status."""

from __future__ import annotations

import time

from livedance.engine.core import Pose
from livedance.osc.sender import OscOut


class OscOutput:
    def __init__(self, osc: OscOut) -> None:
        self.osc = osc
        self.needs_euler = any(t.profile == "td" for t in osc.targets)
        self._last_status = 0.0
        self._ticks_at_status = 0
        self._tracking: bool | None = None

    def event_now(self, address: str, types: str, args: tuple) -> None:
        """Called by the audio thread for beats, onsets and levels as they are found."""
        self.osc.send_event(address, types, args)

    def __call__(self, pose: Pose, engine) -> None:  # an Engine
        seconds = pose.frame / engine.fps
        tracking = not (pose.held or engine.controls.freeze)  # VMC's tracking flag
        if tracking != self._tracking:  # first pose and every change: receivers and takes
            self._tracking = tracking  # learn it before the pose it applies to
            self.osc.send_event("/livedance/tracking", "i", (int(tracking),))
        self.osc.send_pose(
            pose.frame,
            seconds,
            engine.beat_phase(),
            pose.positions,
            pose.quats,
            pose.trans,
            pose.euler,
            tracking,
        )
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
            self._last_status, self._ticks_at_status = now, st.ticks
