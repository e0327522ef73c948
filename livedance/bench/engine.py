"""`livedance bench engine`: the whole engine, measured.

- offline: a music file through the engine as fast as possible (frames per second).
- realtime: a live run through a real audio input (the JACK dummy server: its own, or the
  one JACK_DEFAULT_SERVER names), for `seconds`: tick interval p50/p99 and jitter, dropped
  ticks, model step p50/p99, CPU use, memory at start and end, and the audio-in to OSC-out
  latency measured end to end: an independent JACK client plays clicks into the input;
  each click's time is the JACK cycle that carries it; an OSC receiver timestamps the
  /livedance/onset message that leaves for it.
"""

from __future__ import annotations

import os
import resource
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from livedance.audio.demo import DemoTrack
from livedance.audio.device import DeviceSource, jack_server_running
from livedance.audio.filesource import FileSource
from livedance.config import Config
from livedance.engine.build import build_engine
from livedance.engine.runner import time_steps
from livedance.errors import InputError
from livedance.model.defaults import load_seed
from livedance.model.process import open_runtime
from livedance.osc.output import OscOutput
from livedance.osc.sender import OscOut, parse_target
from livedance.progress import say
from livedance.render.window import PoseSlot
from livedance.show.harness import open_window, show_control, stage_settings, with_window


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024
    return 0.0


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def thread_cpu_s() -> dict[int, float]:
    """CPU seconds (user + system) of each thread of this process, by native id (Linux)."""
    out: dict[int, float] = {}
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return out
    for t in tasks:
        try:
            with open(f"/proc/self/task/{t}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            out[int(t)] = (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            continue
    return out


def process_cpu_s(pid: int | None) -> float:
    """CPU seconds (user + system) of another process (the model's own; Linux), 0 if gone."""
    if pid is None:
        return 0.0
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    try:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / tick
    except (OSError, IndexError, ValueError):
        return 0.0


def _pct(x, q) -> float:
    return round(float(np.percentile(np.asarray(x), q)), 2) if len(x) else 0.0


def offline_fps(model: Path, seconds: float, cfg: Config) -> float:
    import soundfile as sf

    sr = cfg.audio.sample_rate
    with tempfile.TemporaryDirectory() as td:
        f = Path(td) / "music.wav"
        sf.write(f, DemoTrack("house", seed=77, sample_rate=sr).render(seconds)[0], sr)
        rt = _runtime(model, cfg, live=False)
        try:
            eng = build_engine(cfg, FileSource(f, sr), rt, load_seed())
            t0 = time.perf_counter()
            n = eng.run_offline()
            return round(n / (time.perf_counter() - t0), 1)
        finally:
            rt.close()


def _runtime(model: Path, cfg: Config, live: bool = True):  # as [model] says, for a show
    return open_runtime(cfg.model, model, live)


class OnsetProbe:
    """The OSC receiver that times onsets: a plain UDP socket read by one thread, each
    datagram stamped as it arrives and only those holding /livedance/onset kept. (A
    parsing server with a thread per datagram could not keep up with a crew's pose
    stream, a dozen bundles a tick, and held the show's interpreter lock doing it: its
    onsets came in 180 ms late.)"""

    def __init__(self, onsets: list[float]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.server_address = self.sock.getsockname()
        self.onsets = onsets
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        buf = bytearray(65536)
        while not self._stop.is_set():
            try:
                n = self.sock.recv_into(buf)
            except TimeoutError:
                continue
            except OSError:
                return
            t = time.monotonic()
            if buf.find(b"/livedance/onset", 0, n) >= 0:
                self.onsets.append(t)

    def shutdown(self) -> None:
        self._stop.set()
        self._thread.join(2)

    def server_close(self) -> None:
        self.sock.close()


def realtime(model: Path, seconds: float, cfg: Config, window: bool = False) -> dict:
    sr = cfg.audio.sample_rate
    server = os.environ.get("JACK_DEFAULT_SERVER", "")
    jackd = None
    if not server or not jack_server_running(server):
        if not shutil.which("jackd"):
            return {"error": "no JACK server and no jackd to start (apt install jackd2)"}
        server = "livedance_bench"
        jackd = subprocess.Popen(
            ["jackd", "-n", server, "--no-realtime", "-d", "dummy", "-r", str(sr), "-p", "256"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for _ in range(100):
            if jack_server_running(server):
                break
            time.sleep(0.1)
    os.environ["JACK_DEFAULT_SERVER"] = server
    onsets: list[float] = []
    rx = OnsetProbe(onsets)
    # The click player: a 4 ms noise burst every 0.6 s over a faint noise floor.
    rng = np.random.default_rng(0)
    every = int(0.6 * sr)
    click = (rng.uniform(-0.8, 0.8, int(0.004 * sr))).astype(np.float32)
    clicks: list[float] = []
    try:
        return _measure(model, seconds, cfg, onsets, rx, clicks, every, click, rng, window)
    finally:
        rx.shutdown()
        rx.server_close()
        if jackd is not None:
            jackd.terminate()
            jackd.wait(10)


def _with_window(eng, cfg: Config, seconds: float) -> dict:
    """Run the engine for `seconds` with the projection window open, as the show does
    (the window on this thread, the engine's tick on another): what the window drew."""
    settings, monitor = stage_settings(cfg)
    win = open_window(cfg, settings, monitor, show_control(eng, settings))
    if win is None:
        raise InputError("bench engine --window: no display to open the window on")
    slot = PoseSlot()
    eng.outputs.append(slot)
    t0 = time.monotonic()
    with win:
        with_window(win, slot, threading.Event(), lambda: eng.run(seconds), on_close=eng.stop)
        frames = win.frames
        scale = win.budget.scale
    return {
        "size": [cfg.render.width, cfg.render.height],
        "fps": round(frames / max(time.monotonic() - t0, 1e-9), 1),
        "render_scale": round(float(scale), 3),
    }


def _measure(
    model, seconds, cfg: Config, onsets, rx, clicks, every, click, rng, window: bool = False
) -> dict:
    import jack

    sr = cfg.audio.sample_rate
    client = jack.Client("livedance_bench_clicks", no_start_server=True)
    port = client.outports.register("out")
    state = {"pos": 0}

    @client.set_process_callback
    def process(frames: int) -> None:
        buf = port.get_array()
        buf[:] = rng.normal(0, 1e-3, frames).astype(np.float32)
        p0 = state["pos"]
        for k in range(frames):
            phase = (p0 + k) % every
            if phase < len(click):
                buf[k] += click[phase]
                if phase == 0:
                    clicks.append(time.monotonic() + k / sr)
        state["pos"] = p0 + frames

    src = DeviceSource("system", sr, cfg.audio.block_size)
    osc = OscOut([parse_target(f"127.0.0.1:{rx.server_address[1]}")])
    eng = build_engine(
        cfg, src, _runtime(model, cfg), load_seed(), [OscOutput(osc)], input_latency_s=0.0
    )
    # The same model and session options timed alone first: what a step costs without
    # the show around it.
    alone = time_steps(eng.runtime, eng.motion.history, n=20)
    crew = eng.crew
    crew_info: dict | None = None
    if crew is not None:
        # A crew's batched step beside one dancer's, in this run (issue 33's ratio).
        many = time_steps(eng.runtime, eng.motion.history, n=20, batch=crew.n)
        crew_info = {
            "dancers": crew.n,
            "role": crew.role,
            "step_one_alone_ms": _pct(alone, 50),
            "step_crew_alone_ms": _pct(many, 50),
            "crew_over_one": round(_pct(many, 50) / max(_pct(alone, 50), 1e-9), 2),
        }
        if crew.free:
            alone = many  # (what the show steps)
    strides: list[int] = []
    eng.outputs.append(lambda _pose, e: strides.append(e.motion.stride))
    rss0, cpu0, wall0 = _rss_mb(), _cpu_s(), time.monotonic()
    threads0 = thread_cpu_s()
    model_pid = getattr(eng.runtime, "pid", None)  # the model's own process, if it has one
    model_cpu0 = process_cpu_s(model_pid)
    # Threads' CPU is sampled while they run (an ended thread's is gone from /proc).
    threads1: dict[int, float] = {}
    sampling = threading.Event()

    def sample() -> None:
        while not sampling.wait(0.25):
            for tid, v in thread_cpu_s().items():
                threads1[tid] = max(v, threads1.get(tid, 0.0))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    result: dict = {}
    drawn: dict = {}

    def connect() -> None:  # the click player into the capture process's input port
        for _ in range(100):
            ins = [
                p
                for p in client.get_ports(is_input=True, is_audio=True)
                if not p.name.startswith("system:")
            ]
            if ins:
                break
            time.sleep(0.05)
        for p in ins:
            for c in client.get_all_connections(p):
                client.disconnect(c, p)
            client.connect(port, p)
        clicks.clear()  # only clicks that reach the input count

    try:
        with client:
            threading.Thread(target=connect, daemon=True).start()
            if window:
                drawn.update(_with_window(eng, cfg, seconds))
            else:
                eng.run(seconds)
        wall = time.monotonic() - wall0
        cpu = (_cpu_s() - cpu0) / wall * 100
        sampling.set()
        sampler.join(2)
        used = {t: threads1[t] - threads0.get(t, 0.0) for t in threads1}
        per_thread = {
            name: round(100 * used.pop(tid, 0.0) / wall, 1) for name, tid in eng.thread_ids.items()
        }
        per_thread["other (onnxruntime pool, capture, OSC)"] = round(
            100 * sum(used.values()) / wall, 1
        )
        if model_pid is not None:
            per_thread["model process"] = round(
                100 * (process_cpu_s(model_pid) - model_cpu0) / wall, 1
            )
        lat = []
        arr = np.array(onsets)
        for t in clicks[2:]:
            after = arr[(arr > t) & (arr < t + 0.3)]
            if len(after):
                lat.append((after[0] - t) * 1000)
        st = eng.stats
        iv = np.array(st.tick_intervals_ms)
        period = 1000 / eng.fps
        result = {
            "seconds": seconds,
            "fps": round(st.ticks / max(seconds, 1e-9), 2),
            "tick_ms": {"p50": _pct(iv, 50), "p99": _pct(iv, 99)},
            "jitter_ms_p99": _pct(np.abs(iv - period), 99),
            "dropped_ticks": int(st.dropped_ticks),
            "held_frames": int(st.held_frames),
            "held_percent": round(100.0 * st.held_frames / max(st.ticks, 1), 3),
            "stride": eng.stride_now(),
            "stride_mode": "auto" if cfg.model.stride == 0 else "fixed",
            "groove": cfg.engine.groove,
            "window": drawn or None,
            "model_process": model_pid is not None,
            "model_restarts": int(getattr(eng.runtime, "restarts", 0)),
            "stride_changes": eng.tuner.changes,
            "revivals": int(st.revivals),
            "model_step_ms": {"p50": _pct(st.step_ms, 50), "p99": _pct(st.step_ms, 99)},
            "model_step_alone_ms": {"p50": _pct(alone, 50), "p99": _pct(alone, 99)},
            "step_in_show_over_alone": round(_pct(st.step_ms, 50) / max(_pct(alone, 50), 1e-9), 2),
            "stride_histogram": {str(k): strides.count(k) for k in sorted(set(strides))},
            "cpu_percent_per_thread": per_thread,
            "cpu_percent": round(cpu, 1),
            "rss_mb": {"start": round(rss0, 1), "end": round(_rss_mb(), 1)},
            "audio_to_osc_ms": {"p50": _pct(lat, 50), "p99": _pct(lat, 99)},
            "clicks_detected": f"{len(lat)}/{max(len(clicks) - 2, 0)}",
        }
        if crew is not None and crew_info is not None:
            crew_info["role_at_end"] = crew.role
            crew_info["fallbacks"] = crew.fallbacks
            result["crew"] = crew_info
    finally:
        osc.close()
        eng.runtime.close()
        if src.status().running:
            src.stop()
    return result


def run_bench(model: Path, seconds: float, cfg: Config, window: bool = False) -> dict:
    """The show's engine as `cfg` configures it: a real-time run through a JACK client
    (`window`: with the projection window open, as a show with one), then offline as fast
    as possible."""
    say(
        f"bench engine: {seconds:g} s in real time on a JACK client"
        + (", the window open" if window else "")
    )
    rt = realtime(model, seconds, cfg, window)
    say("bench engine: offline, as fast as possible")
    m = cfg.model
    return {
        "realtime": rt,
        "offline": {"fps": offline_fps(model, min(seconds, 30.0), cfg)},
        "runtime": {"threads": m.threads, "spin": m.spin},
    }


def format_bench(res: dict) -> str:
    r = res["realtime"]
    if "error" in r:
        head = f"realtime: {r['error']}"
    else:
        head = (
            f"realtime ({r['seconds']:.0f} s): {r['fps']} fps, tick p50 {r['tick_ms']['p50']}"
            f" / p99 {r['tick_ms']['p99']} ms, jitter p99 {r['jitter_ms_p99']} ms, dropped "
            f"{r['dropped_ticks']}, held {r['held_frames']} ({r['held_percent']} %), "
            f"stride {r['stride']} ({r['stride_mode']}), model step p50 "
            f"{r['model_step_ms']['p50']} / p99 "
            f"{r['model_step_ms']['p99']} ms (alone p50 {r['model_step_alone_ms']['p50']} ms: "
            f"{r['step_in_show_over_alone']}x), CPU {r['cpu_percent']} % "
            f"({', '.join(f'{k} {v}' for k, v in r['cpu_percent_per_thread'].items())}), RSS "
            f"{r['rss_mb']['start']} -> {r['rss_mb']['end']} MB, audio-in to OSC-out p50 "
            f"{r['audio_to_osc_ms']['p50']} / p99 {r['audio_to_osc_ms']['p99']} ms "
            f"({r['clicks_detected']} clicks)"
        )
    c = r.get("crew")
    if c:
        head += (
            f"\ncrew of {c['dancers']} ({c['role']}, at the end {c['role_at_end']}): batched "
            f"step alone {c['step_crew_alone_ms']} ms, {c['crew_over_one']}x one dancer's "
            f"{c['step_one_alone_ms']} ms; fell back to unison {c['fallbacks']} times"
        )
    w = r.get("window")
    if w:
        size = f"{w['size'][0]}x{w['size'][1]}"
        head += f"\nwindow {size}: {w['fps']} FPS at render scale {w['render_scale']}"
    return head + f"\noffline: {res['offline']['fps']} frames/s"
