"""The projection window (moderngl-window, glfw): draws the latest pose at the display
rate, fullscreen on a chosen monitor, with keys for cameras, themes, keystone and more.

The engine hands poses to a PoseSlot (one reference swap per tick, no locks); the window
reads the newest whenever it draws, so a slow GPU drops render frames, never output ticks.

Keys: 1-4 camera presets (front, three-quarter, orbit, top), C next camera, T next theme,
A next avatar (mannequin, mannequin-female, capsules, then the show's own files), G next
formation of a crew, B beat accents, H HUD, L trails, Space blackout, +/- dimmer, F
fullscreen, K keystone edit (Tab next corner, arrows move it, Shift = fine, R reset, S
save), Esc/Q close.

A crew's tick (`Pose.crew`, every dancer's pose in stage space) reaches the stage whole:
every dancer is drawn and the camera frames them all.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from livedance.errors import InputError
from livedance.motion.skeleton import SMPL_SKELETON
from livedance.render.budget import FrameBudget
from livedance.render.keystone import IDENTITY
from livedance.render.stage import StageFrame, StageRenderer, StageSettings, is_software
from livedance.render.state import save_state
from livedance.resource import Closing

log = logging.getLogger(__name__)


def rest_pose() -> np.ndarray:
    """The SMPL rest pose standing on the floor: shown until the first pose arrives."""

    p = SMPL_SKELETON.rest_positions().astype(np.float32)
    p[:, 1] -= p[:, 1].min()
    return p


class PoseSlot:
    """Engine output: keeps the newest pose as a StageFrame for the window (a crew's
    tick with every dancer's pose)."""

    needs_euler = False

    def __init__(self) -> None:
        self.frame: StageFrame | None = None
        self._fps = 0.0
        # What the window's frame budget reads: the engine's held-frame and overrun counts
        # and whether the self-tuning stride has run out of room (Engine.strained).
        self.held = self.overruns = 0
        self.strained = False

    def __call__(self, pose, engine) -> None:  # Pose, Engine
        self.held = engine.stats.held_frames
        self.overruns = engine.stats.model_overruns
        self.strained = engine.strained()
        iv = engine.stats.tick_intervals_ms
        if iv:
            self._fps += (1000.0 / max(iv[-1], 1e-3) - self._fps) * 0.05
        ex = engine.ex
        pos, beats = engine.beat_in_bar()
        ph = ex.phrases
        last = ph.last
        crew = getattr(pose, "crew", ())
        self.frame = StageFrame(
            pose.positions,
            quats=pose.quats,
            beat_phase=engine.beat_phase(),
            bpm=engine.bpm(),
            beat_in_bar=pos,
            bar_beats=beats,
            fps=self._fps,
            latency_ms=engine.latency_frames() * 1000.0 / engine.fps,
            level=float(ex.info.rms),
            time=pose.frame / engine.fps,
            bar_in_phrase=ph.bar_in_phrase,
            phrase_bars=ph.phrase_bars,
            new_section=bool(last is not None and last.section and ph.bar_in_phrase == 1),
            crew=tuple((d.positions, d.quats) for d in crew) if len(crew) > 1 else (),
        )


def display_available() -> str | None:
    """None when a window can open, else why not."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY is not set)"
    try:
        import glfw
    except ImportError:
        return "the glfw package is not installed (pip install glfw)"
    glfw.ERROR_REPORTING = "ignore"
    if not glfw.init():
        return f"cannot connect to display {os.environ.get('DISPLAY', '')!r}"
    return None


@dataclass
class Monitor:
    index: int
    name: str
    width: int
    height: int
    refresh: int
    handle: Any  # glfw's monitor pointer


def list_monitors() -> list[Monitor]:
    import glfw

    if not glfw.init():
        return []
    out = []
    for i, m in enumerate(glfw.get_monitors() or []):
        mode = glfw.get_video_mode(m)
        raw: Any = glfw.get_monitor_name(m)  # bytes in some glfw versions, str in others
        name = raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)
        out.append(Monitor(i, name, mode.size.width, mode.size.height, mode.refresh_rate, m))
    return out


def pick_monitor(spec: str, monitors: list[Monitor]) -> Monitor:
    """By index ("1") or name substring ("HDMI"); empty = the first (primary)."""
    if not monitors:
        raise InputError("no monitors found on this display")
    listing = "; ".join(f"{m.index}: {m.name} {m.width}x{m.height}@{m.refresh}Hz" for m in monitors)
    if not spec:
        return monitors[0]
    if spec.strip().isdigit():
        i = int(spec)
        if i < len(monitors):
            return monitors[i]
        raise InputError(f"[render] monitor {spec}: no such monitor; monitors: {listing}")
    hits = [m for m in monitors if spec.lower() in m.name.lower()]
    if not hits:
        raise InputError(
            f"[render] monitor {spec!r}: no monitor name contains it; monitors: {listing}"
        )
    return hits[0]


def _dim(settings: StageSettings, step: float) -> float:
    """The master dimmer one key step up or down, within 0..1."""
    return round(min(1.0, max(0.0, settings.dimmer + step)), 3)


def _gl_finish(glfw):  # a callable or None
    """glFinish as a ctypes call (which releases the interpreter lock while the GPU, or a
    CPU rasteriser, works), from the current context; None if it cannot be had."""
    import ctypes

    try:
        addr = glfw.get_proc_address("glFinish")
    except Exception:  # noqa: BLE001 - optional: without it the lock is held a while
        return None
    return ctypes.CFUNCTYPE(None)(addr) if addr else None


def _lower_priority():  # a restore function or None
    """Nice 10 for the calling thread (Linux: per thread), so the engine's threads win the
    CPU from a software-rasterising window; returns how to undo it where allowed."""
    if not hasattr(os, "setpriority"):
        return None
    tid = threading.get_native_id()
    try:
        old = os.getpriority(os.PRIO_PROCESS, tid)
        os.setpriority(os.PRIO_PROCESS, tid, max(old, 10))
    except OSError as exc:
        log.debug("window thread stays at its priority: %s", exc)
        return None

    def restore() -> None:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, old)
        except OSError:  # raising priority back needs CAP_SYS_NICE: the thread stays nice
            pass

    return restore


class StageWindow(Closing):
    def __init__(
        self,
        settings: StageSettings,
        size=(1280, 720),
        monitor: str = "",
        fullscreen: bool = False,
        shader_dir: str | None = None,
        samples: int | None = None,
        show=None,
        title: str = "livedance",
        save_state_to=None,
        max_fps: float = 0.0,
        scale: float = 0.0,
        min_scale: float = 0.5,
    ) -> None:
        import glfw
        from moderngl_window.context.glfw import Window

        # A software rasteriser (Mesa llvmpipe) starts a thread per core by default and
        # takes the cores the model needs: leave two (model; audio and tick) to the engine.
        # With none left it rasterises on the window's own thread, which run() lowers in
        # priority. Read when the GL context is made; ignored by GPU drivers.
        os.environ.setdefault("LP_NUM_THREADS", str(max(0, (os.cpu_count() or 2) - 2)))
        self._closed = False
        self.settings = settings
        self.show = show  # ShowControl over `settings`: keys change the show through it
        self.monitor_spec = monitor
        self.save_state_to = save_state_to
        monitors = list_monitors()
        self.monitor = pick_monitor(monitor, monitors)
        self.win = Window(
            title=title,
            size=tuple(size),
            resizable=True,
            vsync=True,
            fullscreen=False,
            cursor=not fullscreen,
            samples=0,
        )
        self._glfw = glfw
        self.ctx = self.win.ctx
        self._windowed = (tuple(size), None)
        if fullscreen:
            self.set_fullscreen(True)
        else:
            mx, my = glfw.get_monitor_pos(self.monitor.handle)
            glfw.set_window_pos(self.win._window, mx + 40, my + 40)
        self.fullscreen = fullscreen
        self.stage = StageRenderer(
            self.ctx, self.win.buffer_size, settings, shader_dir=shader_dir, samples=samples
        )
        self.dev = shader_dir is not None
        self.keystone_edit = False
        self.frames = 0
        renderer = self.ctx.info.get("GL_RENDERER", "")
        self.software = is_software(self.ctx)
        self._finish = _gl_finish(glfw)
        self.budget = FrameBudget(
            max_fps=max_fps or self.monitor.refresh or 60,
            scale=scale or 1.0,
            auto=not scale,
            min_scale=min_scale,
        )
        log.info(
            "window: %s, frame cap %.0f FPS, render scale %s",
            renderer,
            self.budget.max_fps,
            "auto" if not scale else f"{scale:g}",
        )
        self.win.key_event_func = self._on_key
        self.win.resize_func = lambda w, h: None

    def set_fullscreen(self, on: bool) -> None:
        glfw, m = self._glfw, self.monitor
        if on:
            glfw.set_window_monitor(self.win._window, m.handle, 0, 0, m.width, m.height, m.refresh)
            self.win.cursor = False
        else:
            (w, h), _ = self._windowed
            mx, my = glfw.get_monitor_pos(m.handle)
            glfw.set_window_monitor(self.win._window, None, mx + 40, my + 40, w, h, 0)
            self.win.cursor = True
        self.fullscreen = on

    # -- keys --
    # One table: a key is a parameter change or an action of the show (ShowControl, like
    # OSC and MIDI: validated, and logged in a recording). Window-only keys (fullscreen,
    # keystone editing, save, close) are handled in _on_key.
    KEYS = {
        "NUMBER_1": ("camera", "front"),
        "NUMBER_2": ("camera", "three_quarter"),
        "NUMBER_3": ("camera", "orbit"),
        "NUMBER_4": ("camera", "top"),
        "C": ("next_camera", None),
        "T": ("next_theme", None),
        "A": ("next_avatar", None),
        "G": ("next_formation", None),  # a crew's formation (the engine walks them there)
        "B": ("beat_accents", lambda s: not s.beat_accents),
        "H": ("hud", lambda s: not s.hud),
        "L": ("trail_length", lambda s: 0 if s.trail_length else 60),
        "SPACE": ("blackout_toggle", None),
        "EQUAL": ("dimmer", lambda s: _dim(s, 0.1)),
        "NUMPAD_ADD": ("dimmer", lambda s: _dim(s, 0.1)),
        "MINUS": ("dimmer", lambda s: _dim(s, -0.1)),
        "NUMPAD_SUBTRACT": ("dimmer", lambda s: _dim(s, -0.1)),
    }

    def _on_key(self, key, action, modifiers) -> None:
        k = self.win.keys
        if action != k.ACTION_PRESS:
            return
        show = self.show
        fine = 0.001 if modifiers.shift else 0.01
        if key in (k.ESCAPE, k.Q):
            self.win.close()
        elif self.keystone_edit and key in (k.LEFT, k.RIGHT, k.UP, k.DOWN):
            dx = {k.LEFT: -fine, k.RIGHT: fine}.get(key, 0.0)
            dy = {k.DOWN: -fine, k.UP: fine}.get(key, 0.0)
            corners = list(self.settings.keystone)
            i = show.keystone_corner
            corners[2 * i] += dx
            corners[2 * i + 1] += dy
            self._do(lambda: show.set_keystone(corners))
        elif self.keystone_edit and key == k.TAB:
            show.action("keystone_corner")
        elif self.keystone_edit and key == k.R:
            self._do(lambda: show.set_keystone(list(IDENTITY)))
        elif key == k.S:
            self.save()
        elif key == k.K:
            self.keystone_edit = not self.keystone_edit
            log.info("keystone edit %s", "on" if self.keystone_edit else "off")
        elif key == k.F:
            self.set_fullscreen(not self.fullscreen)
        else:
            for name, (what, value) in self.KEYS.items():
                if getattr(k, name, None) == key:
                    if value is None:
                        self._do(lambda w=what: show.action(w))
                    else:
                        v = value(self.settings) if callable(value) else value
                        self._do(lambda w=what, v=v: show.set(w, v))
                    break

    def _do(self, change) -> None:
        try:
            change()
        except ValueError as exc:  # e.g. a keystone corner pushed past its range
            log.warning("key ignored: %s", exc)

    def save(self) -> None:
        path = save_state(self.settings.keystone, self.monitor_spec, self.save_state_to)
        log.info("stage calibration saved to %s", path)

    # -- loop --
    def run(
        self,
        slot: PoseSlot,
        stop: threading.Event,
        duration: float | None = None,
        max_fps: float | None = None,
    ) -> int:
        """Draw until the window closes, `stop` is set or `duration` passes; returns the
        number of frames drawn. Paced by the frame budget (render/budget.py): at most the
        display rate (or `max_fps`), less while the engine is short of CPU, at a render
        scale that keeps a frame within its share of the period; until the first pose
        arrives (the engine's warm-up times its model steps) it draws the rest pose at
        10 FPS. On a software rasteriser this thread runs at low priority (nice 10)."""
        budget = self.budget
        if max_fps:
            budget.max_fps = budget.cap = float(max_fps)
        restore = _lower_priority() if self.software else None
        t0 = time.perf_counter()
        next_t = t0
        last_reload = last_check = t0
        last = (slot.held, slot.overruns)
        rest = StageFrame(rest_pose())
        try:
            while not self.win.is_closing and not stop.is_set():
                now = time.perf_counter()
                if duration is not None and now - t0 >= duration:
                    break
                if self.dev and now - last_reload > 0.5:
                    self.stage.shaders.reload_changed()
                    last_reload = now
                if list(self.stage.keystone.corners) != list(self.settings.keystone):
                    try:
                        self.stage.keystone.set(self.settings.keystone)
                    except ValueError as exc:
                        log.warning("keystone: %s", exc)
                        self.settings.keystone = list(self.stage.keystone.corners)
                if now - last_check >= 0.5:  # the engine's pressure, twice a second
                    counts = (slot.held, slot.overruns)
                    budget.engine(slot.strained or counts != last, now - last_check)
                    last, last_check = counts, now
                frame = slot.frame if slot.frame is not None else rest
                self.stage.draw_scaled(
                    frame, self.ctx.screen, self.win.buffer_size, budget.scale, finish=self._finish
                )
                self.win.swap_buffers()
                budget.frame_done((time.perf_counter() - now) * 1000)
                self.frames += 1
                next_t += budget.period if slot.frame is not None else 0.1
                delay = next_t - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_t = time.perf_counter()  # fell behind: drop, do not catch up
        finally:
            if restore is not None:
                restore()
            if self.keystone_edit or self.settings.keystone != [
                0.0,
                0.0,
                1.0,
                0.0,
                1.0,
                1.0,
                0.0,
                1.0,
            ]:
                try:
                    self.save()
                except OSError as exc:
                    log.warning("could not save the stage calibration: %s", exc)
        return self.frames

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.stage.release()
        self.win.destroy()
