"""The show harness: assemble and run a show from a config (`livedance run`, `livedance
demo`) and replay a recorded take (`livedance replay`), composing the engine with its
outputs (OSC, window, recorder) and controls (OSC in, MIDI)."""

from __future__ import annotations

import logging
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

import numpy as np

from livedance.audio.select import open_source
from livedance.config import Config, to_toml
from livedance.control.link import LinkTempo
from livedance.control.mapping import load_mapping, mapping_path
from livedance.control.midi import MidiInput
from livedance.control.osc_in import ControlServer
from livedance.control.params import ShowControl
from livedance.control.tempo import ExternalTempo
from livedance.engine.build import build_engine
from livedance.engine.controls import Controls
from livedance.errors import ConfigError, InputError, UsageError
from livedance.model.defaults import (
    DEFAULT_SEED,
    default_model_path,
    fit_seed,
    load_seed,
    seed_names,
)
from livedance.model.process import open_runtime
from livedance.model.runtime import FactRuntime
from livedance.osc.output import OscOutput
from livedance.osc.sender import OscOut, check_crew, parse_target
from livedance.record.recorder import Recorder
from livedance.record.replay import replay
from livedance.record.session import open_session
from livedance.render.stage import StageSettings
from livedance.render.state import load_state
from livedance.render.window import PoseSlot, StageWindow, display_available

log = logging.getLogger(__name__)


def open_engine(
    cfg: Config,
    input_spec: str,
    model: str | Path | None,
    targets: list[str],
    realtime: bool = True,
    seed: np.ndarray | None = None,
):
    """The show's engine from `cfg`: the model, the seeds, the audio input `input_spec`
    opened, and OSC to `targets` (the engine itself: `engine.build.build_engine`)."""
    live = realtime and cfg.audio.realtime
    parsed = [parse_target(t, cfg.osc.profile) for t in targets]
    check_crew(parsed, cfg.crew.dancers)  # (a VMC target for a dancer the show lacks)
    rt = open_runtime(cfg.model, model or cfg.model.path or default_model_path(), live)
    # The runtime may be a child process, the source a device: a refusal from here on
    # closes what was opened (nothing outlives a command that did not start).
    opened: list = [rt]
    try:
        rt.check_features(cfg.features.fps)
        if cfg.model.style:
            try:
                rt.set_style(cfg.model.style)
            except InputError as exc:
                raise ConfigError(f"[model] style: {exc}") from None
        seeds = {n: load_seed(n) for n in seed_names()}
        check_dancers(cfg, rt, seeds)
        if seed is None:
            seed = seeds.get(cfg.model.seed_motion or DEFAULT_SEED)
        if seed is None:
            raise ConfigError(
                f"[model] seed_motion {cfg.model.seed_motion!r}: no such seed; "
                f"seeds: {', '.join(seeds)}"
            )
        # A model whose motion window is longer than the seeds (they are 120 frames) is fed
        # each seed after a hold of its first pose, not a window it cannot take.
        frames = rt.config.motion_frames
        seed, held = fit_seed(seed, frames, "the seed motion")
        for name in seeds:
            seeds[name], was_held = fit_seed(seeds[name], frames, f"seed {name!r}")
            held |= was_held
        if held:
            log.warning(
                "the model's motion window is %d frames, longer than the seed motion: "
                "the seed starts with its first pose held",
                frames,
            )
        source = open_source(
            input_spec,
            cfg.audio.sample_rate,
            realtime=realtime and cfg.audio.realtime,
            block_size=cfg.audio.block_size,
            channels=cfg.audio.channels or None,
        )
        opened.append(source)
        osc = OscOut(parsed)
        opened.append(osc)
        eng = build_engine(cfg, source, rt, seed, [OscOutput(osc)], seeds=seeds)
    except BaseException:
        for r in reversed(opened):
            r.close()
        raise
    return eng, osc


def check_dancers(cfg: Config, rt, seeds: dict) -> None:
    """Each [crew.dancer.K]'s style and seed against what the model and the package have
    (a style the model lacks would fail every step of the whole crew): ConfigError. A solo
    show has no crew and reads none of them."""
    if cfg.crew.dancers < 2:
        return
    for k, d in sorted(cfg.crew.dancer.items(), key=lambda kv: int(kv[0])):
        if d.style:
            try:
                FactRuntime.check_style(rt.config, Path(rt.path), d.style)
            except InputError as exc:
                raise ConfigError(f"[crew.dancer.{k}] style: {exc}") from None
        if d.seed and d.seed not in seeds:
            raise ConfigError(
                f"[crew.dancer.{k}] seed: {d.seed!r} is not one of {', '.join(sorted(seeds))}"
            )


def close_engine(eng, osc) -> None:
    """Close what `open_engine` opened: the OSC output, the audio source and the model
    runtime (a model process is ended and reaped)."""
    for r in (osc, eng.source, eng.runtime):
        r.close()


def stage_settings(cfg: Config):
    """The stage settings from [render], with the saved calibration (keystone, monitor)
    laid over them."""

    r = cfg.render
    saved = load_state()
    return StageSettings.from_config(
        r, crew=cfg.crew, keystone=list(saved.get("keystone", r.keystone))
    ), saved.get("monitor", r.monitor)


def show_control(eng, settings) -> ShowControl:
    """What OSC, MIDI and the window's keys change in the show: the engine's controls and
    the stage settings, with the seeds, strides and styles this engine has."""
    show = ShowControl(
        eng.controls,
        settings,
        seeds=list(eng.seeds),
        max_stride=eng.runtime.config.n_pred,
        styles=eng.runtime.styles,
    )
    show.crew = eng.crew
    return show


def open_window(cfg: Config, settings, monitor: str, show):
    """The projection window, or None with a message saying why not (no display)."""

    why = display_available()
    if why is not None:
        print(f"livedance: {why}: running headless (OSC only)", file=sys.stderr)
        return None
    r = cfg.render
    return StageWindow(
        settings,
        size=(r.width, r.height),
        monitor=monitor,
        fullscreen=r.fullscreen,
        shader_dir=r.shader_dir or None,
        samples=None if r.msaa < 0 else r.msaa,
        show=show,
        max_fps=r.max_fps,
        scale=r.scale,
        min_scale=r.min_scale,
    )


def run_show(
    cfg: Config,
    input_spec: str,
    model: str | None,
    targets: list[str],
    duration: float | None,
    quiet: bool = False,
    window: bool | None = None,
) -> dict:
    want_window = cfg.render.window if window is None else window
    eng, osc = open_engine(cfg, input_spec, model, targets)
    recorder = win = None
    # Every resource joins one stack the moment it opens: anything that refuses to start
    # (recorder folder, MIDI port, window, control port) closes what was opened before it,
    # and the end of the show closes them all, in reverse order.
    with ExitStack() as stack:
        stack.callback(eng.runtime.close)
        stack.enter_context(osc)
        if eng.runtime.provider_note and not quiet:
            print(f"livedance: {eng.runtime.provider_note}", file=sys.stderr)
        if eng.controls.smoothing and not quiet:
            print(
                f"livedance: One Euro smoothing adds up to {eng.smoothing_lag_ms():.0f} ms "
                f"of lag on slow motion (min_cutoff {cfg.output.min_cutoff:g} Hz, beta "
                f"{cfg.output.beta:g})",
                file=sys.stderr,
            )
        settings, monitor = stage_settings(cfg)
        show = show_control(eng, settings)
        eng.tempo = show.tempo = ExternalTempo()  # tap tempo, MIDI clock
        if cfg.tempo.source == "link":

            def say(msg: str) -> None:
                if not quiet:
                    print(f"livedance: {msg}", file=sys.stderr)

            link = stack.enter_context(
                LinkTempo(
                    cfg.tempo.link_quantum,
                    cfg.tempo.link_publish,
                    tracked_bpm=lambda: eng.ex.beat.bpm,
                    say=say,
                ).start()
            )
            eng.tempo = show.tempo = link
            say(
                "Link enabled: beat sync follows the session when peers join"
                + (" (and leads its tempo)" if cfg.tempo.link_publish else "")
            )
        if cfg.record.dir:
            recorder = stack.enter_context(
                Recorder(
                    cfg.record.dir,
                    eng.source.sample_rate,
                    eng.fps,
                    config_toml=to_toml(cfg),
                    model_path=eng.runtime.path,
                    record_audio=cfg.record.audio,
                    dancers=cfg.crew.dancers,
                )
            )
            osc.taps.append(recorder)
            eng.audio_taps.append(recorder)
            show.recorder = recorder
            show.on_event = recorder.control
        if cfg.midi.input:
            stack.enter_context(
                MidiInput(
                    cfg.midi.input,
                    load_mapping(mapping_path(cfg.midi.mapping)),
                    show,
                    tempo=eng.tempo,
                    clock=cfg.midi.clock or cfg.tempo.source == "midi",
                    api=cfg.midi.api,
                ).start()
            )
        slot = None
        if want_window and (win := open_window(cfg, settings, monitor, show)) is not None:
            stack.enter_context(win)
            slot = PoseSlot()
            eng.outputs.append(slot)
        if cfg.osc.control_port:
            stack.enter_context(
                ControlServer(
                    eng.controls,
                    cfg.osc.control_port,
                    host=cfg.osc.control_host,
                    allow=cfg.osc.control_allow,
                    show=show,
                ).start()
            )
        if recorder is not None and cfg.record.autostart and recorder.start() is None:
            raise InputError(f"--record: {recorder.error}")
        stop = threading.Event()
        if not quiet:
            stack.callback(print, file=sys.stderr)  # the status line's last line ends
            threading.Thread(target=_status_line, args=(eng, stop), daemon=True).start()
        perform(
            stack,
            win,
            slot,
            stop,
            lambda: eng.run(duration),
            on_stop=eng.stop,
            name="livedance-engine",
        )
    st = eng.stats
    iv = np.array(st.tick_intervals_ms) if st.tick_intervals_ms else np.zeros(1)
    src = eng.source
    ended = getattr(src, "_eof", False) and not getattr(src, "loop", False)
    return {
        "ticks": st.ticks,
        "dropped_ticks": st.dropped_ticks,
        "held": st.held_frames,
        "input_ended": f"{getattr(src, 'path', 'the input')} after "
        f"{src.position / src.sample_rate:.1f} s"
        if ended
        else None,
        "model_steps": eng.motion.steps,
        "tick_ms_p99": float(np.percentile(iv, 99)),
        "window_frames": win.frames if win is not None else 0,
        "window_budget": {
            "scale": win.budget.scale,
            "cap_fps": win.budget.cap,
            "frame_ms": round(win.budget.frame_ms, 1),
            "scale_changes": win.budget.scale_changes,
            "cap_changes": win.budget.cap_changes,
        }
        if win is not None
        else None,
        "takes": [str(t) for t in recorder.takes] if recorder else [],
        "record_error": recorder.error if recorder else None,
    }


@contextmanager
def _signals(on_signal: Callable[[], None]) -> Iterator[None]:
    """SIGINT and SIGTERM call `on_signal` inside the block; the old handlers come back."""
    old = {s: signal.signal(s, lambda *_: on_signal()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def perform(
    stack: ExitStack,
    win,
    slot,
    stop: threading.Event,
    work: Callable[[], None],
    on_stop: Callable[[], None] | None = None,
    name: str = "livedance-worker",
) -> None:
    """The one show loop, for a live show and a replay alike: `work` runs (on a thread
    while the window draws `slot` on this one, or here when headless) until it ends,
    Ctrl-C/SIGTERM or the window closing stop it; `stop` is set at the end either way."""

    def halt() -> None:
        stop.set()
        if on_stop is not None:
            on_stop()

    stack.callback(stop.set)
    stack.enter_context(_signals(halt))
    if win is None:
        work()
    else:
        with_window(win, slot, stop, work, on_close=on_stop, name=name)


def with_window(
    win,
    slot,
    stop: threading.Event,
    work,
    on_close=None,
    name: str = "livedance-worker",
) -> None:
    """Run `work` on a thread while the window draws `slot` on this one (GL lives on the
    main thread); either ending ends both. An exception in `work` is raised here. The
    window is the caller's to close."""
    failed: list[BaseException] = []

    def main() -> None:
        try:
            work()
        except BaseException as exc:  # noqa: BLE001 - reported on the main thread
            failed.append(exc)
        finally:
            stop.set()

    t = threading.Thread(target=main, name=name, daemon=True)
    t.start()
    try:
        win.run(slot, stop)
    finally:
        stop.set()
        if on_close is not None:
            on_close()
        t.join(timeout=10)
    if failed:
        raise failed[0]


def _status_line(eng, stop: threading.Event) -> None:
    last_t, last_ticks = time.monotonic(), 0
    tty = sys.stderr.isatty()
    while not stop.wait(1.0):
        now = time.monotonic()
        st = eng.stats
        fps = (st.ticks - last_ticks) / (now - last_t)
        last_t, last_ticks = now, st.ticks
        src = eng.source.status()
        line = (
            f"fps {fps:5.1f} | bpm {eng.bpm():5.1f} | input latency comp "
            f"{eng.latency_frames() * 1000 / eng.fps:4.0f} ms | dropped {st.dropped_ticks}"
            f" | held {st.held_frames} | stride {eng.stride_now()} | steps "
            f"{eng.motion.steps} | re-seeds {st.revivals}"
            + (f" | {src.message}" if src.lost else "")
        )
        print(("\r" + line) if tty else line, end="" if tty else "\n", file=sys.stderr, flush=True)


def check_span(session, t_from: float | None, t_to: float | None) -> None:
    """--from/--to against the take: UsageError when they leave nothing to replay."""
    if t_from is not None and t_to is not None and t_from >= t_to:
        raise UsageError(f"--from {t_from:g} is not before --to {t_to:g}")
    poses = session.poses
    if not poses:
        return
    length = poses[-1].wall - poses[0].wall
    if t_from is not None and t_from > length:
        raise UsageError(
            f"--from {t_from:g}: the take is {length:.1f} s long; nothing to replay after it"
        )


def run_replay(
    cfg,
    path,
    targets: list[str],
    loop: bool = False,
    t_from: float | None = None,
    t_to: float | None = None,
    window: bool | None = None,
    quiet: bool = False,
) -> dict:
    """`livedance replay`: open the take, send it over OSC and to the window (where a
    display exists), stop on Ctrl-C/SIGTERM, the window closing, or the end: the live
    show's harness (`perform`) with a recorded take for the engine."""

    session = open_session(path)
    check_span(session, t_from, t_to)
    note = session.describe_damage()
    if note and not quiet:
        print(f"livedance replay: {note}", file=sys.stderr)
    result: dict = {"frames": 0}
    with ExitStack() as stack:
        osc = stack.enter_context(OscOut([parse_target(t, cfg.osc.profile) for t in targets]))
        want = cfg.render.window if window is None else window
        settings, monitor = stage_settings(cfg)
        slot = win = None
        # The window's keys change the stage through ShowControl, as in a live show.
        if (
            want
            and (win := open_window(cfg, settings, monitor, ShowControl(Controls(), settings)))
            is not None
        ):
            stack.enter_context(win)
            slot = PoseSlot()
        stop = threading.Event()

        def work() -> None:
            result["frames"] = replay(session, osc, slot, loop, t_from, t_to, stop)

        perform(stack, win, slot, stop, work, name="livedance-replay")
    result.update(
        take=str(session.path), poses=len(session.poses), duration_s=session.duration, damage=note
    )
    return result
