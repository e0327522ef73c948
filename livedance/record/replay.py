"""Replay a recorded take: the recorded poses and events go out over OSC (and to the
window) at their recorded timing. The values are those the live run handed to the OSC
encoder, so the datagrams are byte for byte those of the live run; a crew's take sends
every dancer as the live run did (the window draws dancer 1)."""

from __future__ import annotations

import threading
import time

from livedance.engine.pose import Pose
from livedance.record.session import Session
from livedance.record.stream import PoseRec
from livedance.render.stage import StageFrame


def replay(
    session: Session,
    osc,
    slot=None,
    loop: bool = False,
    t_from: float | None = None,
    t_to: float | None = None,
    stop: threading.Event | None = None,
    speed: float = 1.0,
) -> int:
    """Send the take; returns the number of pose frames sent. `t_from`/`t_to` are seconds
    from the start of the take (wall clock of the recording)."""

    stop = stop or threading.Event()
    poses = session.poses
    if not poses:
        return 0
    w0 = poses[0].wall
    lo = 0.0 if t_from is None else t_from
    hi = float("inf") if t_to is None else t_to
    idx = [i for i, p in enumerate(poses) if lo <= p.wall - w0 <= hi]
    sent = 0
    bpm, bar = 0.0, 0
    tracking = True  # takes before the tracking event: poses were sent as tracking

    def note(ev: tuple) -> None:
        nonlocal bpm, bar, tracking
        # The event was checked on load (types match values, numbers finite); a crafted
        # one may still be short or carry a string where a number belongs: it is sent
        # as recorded and leaves the window's beat display as it was.
        args = [x if not isinstance(x, str) else None for x in ev[2]]
        if ev[0] == "/livedance/beat":
            if len(args) > 1 and args[1] is not None:
                bpm = float(args[1])
            if len(args) > 2 and args[2] is not None:  # older takes have no beat-in-bar
                bar = int(args[2])
        elif ev[0] == "/livedance/tracking" and args and args[0] is not None:
            tracking = bool(args[0])

    while idx and not stop.is_set():
        for ev in session.pre_events if idx[0] == 0 else ():
            osc.send_event(*ev)
            note(ev)
        start = time.monotonic()
        base = poses[idx[0]].wall
        for i in idx:
            p = poses[i]
            delay = (p.wall - base) / speed - (time.monotonic() - start)
            if delay > 0 and stop.wait(delay):
                break
            pose = _pose(p)
            osc.send_pose(pose, tracking)
            for ev in session.events[i]:
                osc.send_event(*ev)
                note(ev)
            if slot is not None:
                slot.frame = StageFrame(
                    p.positions,
                    crew=tuple((d.positions, d.quats) for d in pose.crew),
                    beat_phase=p.phase,
                    bpm=bpm,
                    beat_in_bar=bar,
                    fps=session.fps,
                    time=p.wall - w0,
                )
            sent += 1
        if not loop:
            break
        if len(idx) < 2:  # nothing to pace a loop by: one frame would loop at full speed
            stop.wait(1.0 / session.fps)
    return sent


def _pose(p: PoseRec) -> Pose:
    """A recorded tick as the outputs take it: dancer 1's pose, with the crew's poses."""
    pose = Pose(p.frame, p.positions, p.quats, p.trans, p.euler, False, p.seconds, p.phase)
    if p.crew:
        others = [
            Pose(p.frame, d.positions, d.quats, d.trans, d.euler, False, p.seconds, p.phase, k)
            for k, d in enumerate(p.crew[1:], start=2)
        ]
        pose.crew = (pose, *others)
    return pose
