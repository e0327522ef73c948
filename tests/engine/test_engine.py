import threading

import numpy as np
import pytest
import torch
from udp_peer import UdpPeer

from livedance.audio.demo import DemoSource
from livedance.engine.forecast import MotionState
from livedance.engine.runner import Engine
from livedance.model.config import load_model_config
from livedance.model.defaults import load_seed
from livedance.model.export import export_onnx, identity_norm
from livedance.model.fact import FACT
from livedance.model.runtime import FactRuntime
from livedance.osc.output import OscOutput
from livedance.osc.sender import OscOut, parse_target


def collect(eng):
    poses = []
    eng.outputs.append(lambda pose, e: poses.append(pose))
    return poses


def offline_positions(path, **controls):
    """Joint positions of a 2-s offline dance of `path` to demo house with `controls` set;
    and the engine, to look at after."""
    eng = Engine(
        DemoSource("house", seed=2, realtime=False, seconds=2),
        FactRuntime(path),
        load_seed(),
        [],
        stride=4,
    )
    for k, v in controls.items():
        setattr(eng.controls, k, v)
    poses = collect(eng)
    eng.run_offline()
    return np.array([p.positions for p in poses]), eng


def test_offline_run_one_pose_per_hop_and_deterministic(tiny_model):
    rt = FactRuntime(tiny_model)
    runs = []
    for _ in range(2):
        eng = Engine(
            DemoSource("house", seed=2, realtime=False, seconds=3), rt, load_seed(), [], stride=4
        )
        poses = collect(eng)
        assert eng.run_offline() == 180
        runs.append(np.array([p.positions for p in poses]))
        # Beat sync plays the motion at 0.8-1.25x: steps follow the motion clock.
        assert eng.motion.steps >= eng.motion_frame // 4 - 1 and eng.stats.held_frames == 0
        assert 0.8 * 179 - 2 <= eng.mtime <= 1.25 * 179 + 2
    assert np.array_equal(runs[0], runs[1])
    assert np.isfinite(runs[0]).all()


def test_stride_crossfade_has_no_pops(tiny_model):
    rt = FactRuntime(tiny_model)
    jumps = {}
    for stride in (1, 8):
        eng = Engine(
            DemoSource("funk", seed=3, realtime=False, seconds=4),
            rt,
            load_seed(),
            [],
            stride=stride,
        )
        poses = collect(eng)
        eng.run_offline()
        p = np.array([x.positions for x in poses])[30:]
        jumps[stride] = np.abs(np.diff(p, axis=0)).max()
    assert jumps[8] < 3 * jumps[1] + 0.02  # stride 8 no jumpier than stride 1 by much


def test_nan_model_output_is_recovered_by_reseeding(tmp_path):
    torch.manual_seed(0)
    cfg = load_model_config("tiny")
    model = FACT(cfg).eval()
    with torch.no_grad():
        model.head.bias.fill_(float("nan"))
    path = export_onnx(model, identity_norm(cfg), tmp_path / "nan.onnx")[0]
    from livedance.errors import InputError

    with pytest.raises(InputError, match="nan.onnx: the model outputs NaN"):
        FactRuntime(path)  # refused at load...
    # ...and a model that goes bad mid-show (load check off) is recovered by re-seeding.
    eng = Engine(
        DemoSource("house", seed=4, realtime=False, seconds=2),
        FactRuntime(path, check=False),
        load_seed(),
        [],
        stride=4,
    )
    poses = collect(eng)
    eng.run_offline()
    assert eng.motion.reseeds > 0 and len(poses) == 120
    assert all(np.isfinite(p.positions).all() for p in poses)


def test_late_model_holds_the_pose_instead_of_stalling(tiny_model):
    rt = FactRuntime(tiny_model)
    state = MotionState(rt, load_seed(), stride=4)
    music = np.zeros((rt.config.audio_frames, 35), np.float32)
    state.step(music, 0)
    vec, held = state.vector_at(100)  # far past the forecast
    assert held and np.isfinite(vec).all()
    state.step(music, 50)  # the model was late: history jumps to the audio clock
    assert state.c == 54


def test_realtime_engine_streams_osc_with_controls(tiny_model):
    # Raw sockets with large buffers, decoded afterwards: a python-osc server thread
    # cannot keep up with a 60 FPS td stream on a slow machine (it drops, the show not).
    rx = UdpPeer()
    rx_td = UdpPeer()
    try:
        osc = OscOut(
            [
                parse_target(f"127.0.0.1:{rx.port}"),
                parse_target(f"127.0.0.1:{rx_td.port}/td"),
                parse_target("no-such-host.invalid:9000"),
            ]
        )  # skipped, not fatal
        eng = Engine(
            DemoSource("house", seed=5, realtime=True, bpm=120),
            FactRuntime(tiny_model),
            load_seed(),
            [OscOutput(osc)],
            stride=4,
        )
        eng.controls.energy = 0.5
        threading.Timer(1.5, lambda: setattr(eng.controls, "freeze", True)).start()
        eng.run(duration=4.0)
        rx.close(quiet_s=0.3)
        rx_td.close(quiet_s=0.3)
        st = eng.stats
        # ~60 ticks a second; a tick the VM stalled past is counted as dropped, not lost.
        assert 200 <= st.ticks + st.dropped_ticks <= 260 and st.ticks >= 120
        frames = rx.messages(address="/livedance/frame")
        assert len(frames) >= 0.9 * 3 * st.ticks
        assert rx.addresses("/livedance/beat") and rx.addresses("/livedance/status")
        assert rx.addresses("/livedance/audio/rms")
        assert len(rx_td.addresses("/livedance/p1/pelvis:tx")) >= 0.9 * st.ticks
        # Frozen after 1.5 s: the last second of poses does not move.
        pel = rx.messages(address="/livedance/p1/left_wrist/pos")
        assert np.allclose(pel[-30], pel[-1])
        iv = np.array(st.tick_intervals_ms)
        assert np.median(iv) == pytest.approx(1000 / 60, abs=1.0)
    finally:
        rx.close()
        rx_td.close()


def test_demo_path_needs_no_portaudio_or_display(tiny_model):
    import json
    import subprocess
    import sys

    code = (
        "import sys, json\n"
        "from livedance.config import Config\n"
        "from livedance.show.harness import open_engine\n"
        f"eng, osc = open_engine(Config(), 'demo', {str(tiny_model)!r}, ['127.0.0.1:9479'])\n"
        "eng.run(duration=1.0)\n"
        "print(json.dumps({m: m in sys.modules for m in "
        "('sounddevice', 'moderngl', 'torch', 'jack')} | {'ticks': eng.stats.ticks}))\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "DISPLAY"}
    out = json.loads(
        subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            check=True,
            env=env,
            timeout=120,
        ).stdout
    )
    assert out["ticks"] >= 50
    assert not (out["sounddevice"] or out["moderngl"] or out["torch"] or out["jack"])


def test_newer_model_format_is_refused_before_the_show(tiny_model, tmp_path):
    import onnx

    from livedance.errors import InputError

    proto = onnx.load(str(tiny_model))
    for p in proto.metadata_props:
        if p.key == "livedance_format":
            p.value = "99"
    f = tmp_path / "future.onnx"
    onnx.save(proto, str(f))
    with pytest.raises(InputError, match="model format 99 is newer"):
        FactRuntime(f)
    for p in proto.metadata_props:
        if p.key == "livedance_format":
            p.value = "abc"
    onnx.save(proto, str(f))
    with pytest.raises(InputError, match="livedance_format 'abc' is not a format number"):
        FactRuntime(f)
    plain = tmp_path / "plain.onnx"
    del proto.metadata_props[:]
    onnx.save(proto, str(plain))
    with pytest.raises(InputError, match="not a livedance model"):
        FactRuntime(plain)


def test_beat_sync_rate_stays_in_range_and_is_1x_without_tempo():
    from livedance.engine.clock import BeatSync

    sync = BeatSync(60.0)
    sync.kbeats = np.array([5.0, 40.0])
    rates = []
    for _ in range(60):
        sync.advance(0.2, 120.0)
        rates.append(sync.rate)
    assert sync.lo <= min(rates) and max(rates) <= sync.hi
    off = BeatSync(60.0)
    off.kbeats = np.array([3.0])
    for _ in range(30):
        off.advance(0.5, 0.0)  # no tempo: 1x
    assert off.rate == 1.0 and off.m == 29.0


@pytest.mark.parametrize(
    ("bpm", "level"),
    [(60.0, 2.0), (80.0, 2.0), (120.0, 1.0), (150.0, 1.0), (180.0, 0.5), (240.0, 0.5)],
)
def test_beat_sync_picks_the_metrical_level_needing_least_warp(bpm, level):
    """A dance stepping every 30 frames (120 steps a minute) on music at `bpm`: the level
    (kinematic beats per music beat) is the one whose grid is nearest the dance's own."""
    from livedance.engine.clock import BeatSync

    sync = BeatSync(60.0)
    sync.k_period = 30.0
    beat = 60.0 * 60.0 / bpm
    for f in range(int(6 * beat) + 2):  # six beats: past the hysteresis (four)
        sync.advance((f % beat) / beat, bpm, int(f // beat))
    assert sync.level == level
    assert sync.level_changes == (0 if level == 1.0 else 1)


def test_beat_sync_level_has_hysteresis():
    from livedance.engine.clock import BeatSync

    sync = BeatSync(60.0)
    sync.k_period = 30.0
    # 134 BPM: level 1 needs rate 1.12, level 2 0.56 (out of range): level 1 holds; a
    # short burst of another tempo does not switch it.
    for f in range(600):
        sync.advance(0.3, 134.0, f // 27)
    assert sync.level == 1.0
    for f in range(30):  # two beats at 240 BPM
        sync.advance(0.3, 240.0, f // 15)
    assert sync.level == 1.0 and sync.level_changes == 0


def _frozen_model(tmp_path):
    """A FACT whose head ignores its input and predicts one standing pose (a dancer who
    stopped), the state the low-energy guard exists for."""
    cfg = load_model_config("tiny")
    model = FACT(cfg).eval()
    rest = torch.zeros(cfg.motion_dim)
    rest[1] = 0.92
    rest[3:] = torch.eye(3).reshape(-1).repeat(24)
    with torch.no_grad():
        model.head.weight.zero_()
        model.head.bias.copy_(rest)
    return export_onnx(model, identity_norm(cfg), tmp_path / "frozen.onnx")[0]


def test_a_dancer_who_stops_is_reseeded_on_a_bar_line(tmp_path):
    from livedance.model.defaults import load_seed, seed_names

    rt = FactRuntime(_frozen_model(tmp_path))
    seeds = {n: load_seed(n) for n in seed_names()}
    eng = Engine(
        DemoSource("house", seed=3, realtime=False, seconds=36, bpm=120),
        rt,
        load_seed(),
        [],
        stride=4,
        seeds=seeds,
    )
    eng.section_reseed = False  # (the guard's re-seeds alone)
    bars = []
    eng.audio_taps.append(
        type(
            "Tap",
            (),
            {
                "audio": lambda self, hop, f, x: bars.append(
                    (f, (eng.beat_count(), eng.beat_in_bar()[0]), eng.stats.revivals)
                )
            },
        )()
    )
    eng.run_offline()
    assert eng.stats.revivals >= 2  # it stopped again after each re-seed
    # Each re-seed came at least two bars (4 s at 120 BPM) after the dance stopped...
    first = next(f for f, _, r in bars if r >= 1)
    assert first >= 2 * 4 * 0.5 * 60
    # ...and on a bar line: a downbeat (beat 1 of the bar), or every 4th beat while the
    # bar is not known yet.
    at = [b for (f, b, r), (_, _, r0) in zip(bars[1:], bars[:-1], strict=True) if r > r0]
    assert at and all(pos == 1 or (pos == 0 and n % 4 == 0) for n, pos in at), at


def test_reseed_stands_and_faces_where_the_dancer_is():
    from livedance.engine.shaping import align_to, heading
    from livedance.motion.rotations import axis_angle_to_matrix

    seed = load_seed()
    here = seed[-1].copy()
    turn = axis_angle_to_matrix(np.array([0.0, 2.0, 0.0]))
    here[3:12] = (turn @ seed[-1, 3:12].reshape(3, 3)).reshape(-1)
    here[[0, 2]] = [3.0, -1.5]
    out = align_to(seed, here)
    assert np.allclose(out[-1, [0, 2]], [3.0, -1.5], atol=1e-5)
    assert heading(out[-1]) == pytest.approx(heading(here), abs=1e-5)
    assert np.allclose(out[:, 1], seed[:, 1])  # height unchanged: feet on the floor
    # The seed's own path is turned, not stretched.
    d0 = np.linalg.norm(np.diff(seed[:, [0, 2]], axis=0), axis=1)
    d1 = np.linalg.norm(np.diff(out[:, [0, 2]], axis=0), axis=1)
    assert np.allclose(d0, d1, atol=1e-5)


def test_unknown_style_is_a_clear_error_at_start_and_a_style_switch_changes_the_dance(tmp_path):
    from livedance.config import Config
    from livedance.errors import ConfigError
    from livedance.show.harness import open_engine

    cfg = load_model_config("tiny")
    cfg = type(cfg).from_dict(dict(cfg.to_dict(), styles=["modern", "salsa"]))
    torch.manual_seed(4)
    path = export_onnx(FACT(cfg).eval(), identity_norm(cfg), tmp_path / "styled.onnx")[0]
    conf = Config()
    conf.model.style = "tango"
    with pytest.raises(ConfigError, match=r"\[model\] style: style 'tango'.*modern, salsa"):
        open_engine(conf, "demo", str(path), [])
    conf.model.style = "salsa"
    eng, osc = open_engine(conf, "demo", str(path), [], realtime=False)
    osc.close()
    assert eng.runtime.style == "salsa" and eng.controls.style == "salsa"
    runs = {style: offline_positions(path, style=style)[0] for style in ("modern", "salsa")}
    assert not np.allclose(runs["modern"], runs["salsa"])


def test_the_vigour_control_reaches_a_model_with_a_vigour_input(tmp_path):
    """The show's vigour (config, OSC, MIDI) is what the model is asked for at the next
    step; a different vigour changes the dance."""
    cfg = load_model_config("tiny")
    cfg = type(cfg).from_dict(dict(cfg.to_dict(), vigour=True))
    torch.manual_seed(4)
    model = FACT(cfg).eval()
    torch.nn.init.normal_(model.vigour.weight, std=0.5)  # trained weights are not zero
    norm = dict(identity_norm(cfg), vigour_mean=np.float32(0), vigour_std=np.float32(1))
    path = export_onnx(model, norm, tmp_path / "vigour.onnx")[0]
    runs = {}
    for z in (-1.0, 2.0):
        runs[z], eng = offline_positions(path, vigour=z)
        assert eng.runtime.vigour == pytest.approx(eng.vigour_now(), abs=1e-3)
    assert not np.allclose(runs[-1.0], runs[2.0])
    # The music's level lowers what is asked: the control in the loud body of a track,
    # VIGOUR_SPAN less in a quiet breakdown, in between on the way.
    from livedance.engine.runner import VIGOUR_SPAN

    eng.controls.vigour = 1.0
    eng.variation_span = eng.variation = 0.0  # (the phrase's variation: the next test)
    for level, want in ((1.0, 1.0), (0.2, 1.0 - VIGOUR_SPAN), (0.55, 1.0 - VIGOUR_SPAN / 2)):
        eng.music_level.now, eng.music_level.ref = level, 1.0
        assert eng.vigour_now() == pytest.approx(want)
        eng._apply_controls()
        assert eng.runtime.vigour == pytest.approx(want)


def test_each_phrase_asks_for_another_vigour_held_through_the_phrase(tmp_path):
    """[engine] variation: at every phrase start (the phrase tracker's, variation_bars
    bars long) the vigour asked moves by a new seeded draw within +-variation, and stays
    there until the next phrase."""
    cfg = load_model_config("tiny")
    cfg = type(cfg).from_dict(dict(cfg.to_dict(), hypotheses=3))
    torch.manual_seed(4)
    path = export_onnx(FACT(cfg).eval(), identity_norm(cfg), tmp_path / "h.onnx")[0]

    def phrased() -> tuple[Engine, list[float]]:
        """18 s of house offline, a new variation within +-1.5 every 2 bars: the engine,
        and the variation at each output tick."""
        eng = Engine(
            DemoSource("house", seed=2, realtime=False, seconds=18),
            FactRuntime(path),
            load_seed(),
            [],
            stride=4,
        )
        eng.variation_span, eng.variation_bars = 1.5, 2
        seen: list[float] = []
        eng.outputs.append(lambda pose, e: seen.append(e.variation))
        eng.run_offline()
        return eng, seen

    eng, values = phrased()
    changes = [i for i in range(1, len(values)) if values[i] != values[i - 1]]
    # 18 s of 120-BPM house: ~9 bars, the bar known after ~2 of them and a phrase found
    # every 2 from then: two to four draws, each within the span, each held for about two
    # bars (240 frames at 2 s a bar)
    assert 2 <= len(changes) <= 4, changes
    assert all(abs(v) <= 1.5 for v in values) and len(set(values)) >= 3
    assert min(np.diff(changes)) > 150
    eng.music_level.now, eng.music_level.ref = 1.0, 1.0  # loud: the control's vigour
    assert eng.vigour_now() == pytest.approx(eng.controls.vigour + values[-1])
    eng2, again = phrased()
    assert again == values  # seeded: offline repeats
    eng2.variation_span = 0.0
    eng2._phrase_line = True
    eng2._apply_controls()
    assert eng2.variation == 0.0  # off: nothing added


def test_a_dancer_gone_wild_is_reseeded_at_once():
    from livedance.engine.guard import Reviver

    r = Reviver(60.0)
    for _ in range(6):  # 24 frames of a pelvis 3 m up: not yet half a second
        r.update(1.0, 120.0, 4, pelvis_y=3.0)
    assert not r.fire(bar_line=False)
    for _ in range(2):
        r.update(1.0, 120.0, 4, pelvis_y=3.0)
    assert r.fire(bar_line=False) and r.count == 1 and r.wild == 1
    for _ in range(10):
        r.update(9.0, 120.0, 4)  # joints at 9 m/s
    assert r.fire(bar_line=False) and r.wild == 2
    r.update(1.0, 120.0, 4)  # a normal dance: nothing due
    assert not r.fire(bar_line=True)


def test_a_dancer_who_runs_away_is_reseeded_on_a_bar_line():
    from livedance.engine.guard import Reviver

    r = Reviver(60.0)
    bar = 120  # frames at 120 BPM
    for _ in range(bar // 4):  # a bar at 3 m/s, then one at 1 m/s: a burst, not a runaway
        r.update(3.0, 120.0, 4)
    for _ in range(bar // 4):
        r.update(1.0, 120.0, 4)
    assert not r.fire(bar_line=True)
    for _ in range(2 * bar // 4):  # two bars over `top`
        r.update(3.0, 120.0, 4)
    assert not r.fire(bar_line=False)  # waits for the bar line
    assert r.fire(bar_line=True) and r.reason == "ran away" and r.wild == 0
    r.update(1.0, 120.0, 4)
    assert not r.fire(bar_line=True)


def test_a_calm_dancer_in_a_breakdown_is_not_reseeded_but_a_calm_dancer_in_the_drop_is():
    """The guard's floor follows the music's level: on the demo house track's drumless
    breakdown (RMS ~0.23 of the body) a slow dance is the music's, not a dancer who gave
    up; after the drop the same slow dance is re-seeded on a bar line."""
    from livedance.audio.demo import DemoTrack
    from livedance.engine.guard import MusicLevel, Reviver
    from livedance.features.extractor import FeatureExtractor

    tr = DemoTrack("house", seed=1300, bpm=120.0)
    bar = 2.0
    audio, _ = tr.render(42 * bar)
    hop = tr.sample_rate // 60
    ex = FeatureExtractor(tr.sample_rate, 60)
    lvl = MusicLevel(60.0)
    r = Reviver(60.0)
    fired = []
    for i in range(len(audio) // hop):
        ex.process(audio[i * hop : (i + 1) * hop])
        lvl.update(ex.info.rms)
        t = i / 60
        if i % 4 == 0:  # a model step every 4 frames, the dancer at a calm 0.1 m/s
            r.update(0.1, 120.0, 4, level=lvl.relative)
            if r.fire(bar_line=i % 240 == 0):
                fired.append(t / bar)
    in_breakdown = [b for b in fired if 26 <= b < 32]
    after_drop = [b for b in fired if 34 <= b < 42]
    assert not in_breakdown, fired
    assert after_drop, fired
    assert Reviver(60.0).floor_at(0.2) == 0.0 and Reviver(60.0).floor_at(1.0) == 0.25
    assert MusicLevel(60.0).relative == 1.0  # silence before anything: no verdict
    lvl.update(float("nan"))  # a bad sample does not poison it
    assert np.isfinite(lvl.relative)


def test_a_dancer_still_calm_when_the_drop_comes_is_reseeded_on_its_first_bar_line():
    """After the breakdown the guard does not wait two bars of a slow dance at the full
    floor: a body moving under twice the floor when the music comes back is re-seeded on
    the drop's first bar line (once); a dancer already moving is left alone."""
    from livedance.audio.demo import DemoTrack
    from livedance.engine.guard import MusicLevel, Reviver
    from livedance.features.extractor import FeatureExtractor

    tr = DemoTrack("house", seed=1300, bpm=120.0)
    audio, _ = tr.render(36 * 2.0)
    hop = tr.sample_rate // 60
    fired: dict[float, list] = {}
    for speed in (0.3, 0.8):  # above the floor (0.25) but calm / dancing
        ex = FeatureExtractor(tr.sample_rate, 60)
        lvl, r = MusicLevel(60.0), Reviver(60.0)
        fired[speed] = []
        for i in range(len(audio) // hop):
            ex.process(audio[i * hop : (i + 1) * hop])
            lvl.update(ex.info.rms)
            if i % 4 == 0:
                r.update(speed, 120.0, 4, level=lvl.relative)
                if r.fire(bar_line=i % 120 == 0):  # a bar is 2 s
                    fired[speed].append((i / 120, r.reason))
    # bars 24-31 are the breakdown; the drop starts at bar 32: its first bar line after
    # the music is back is bar 33
    assert fired[0.3] == [(33.0, "drop")], fired
    assert fired[0.8] == [], fired


def test_stride_tuner_picks_the_smallest_affordable_stride_with_hysteresis():
    from livedance.engine.stride import StrideTuner

    t = StrideTuner(60.0, 20, lo=1, margin=2.0, settle_s=1.0)
    # 6 ms steps: 12 ms of budget with the margin fits one frame (16.7 ms).
    assert t.warmup([6.0] * 5) == 1
    # The machine gets busy: 30 ms steps need 60 ms = 4 frames; the move up is at once.
    for _ in range(10):
        t.update(30.0)
    assert t.stride == 4
    # Free again: it comes down one step at a time, only after settle_s of spare time.
    for _ in range(2):
        t.update(6.0)
    assert t.stride == 4  # the p95 still remembers the busy steps
    for _ in range(200):
        t.update(6.0)
    assert t.stride == 1 and t.changes >= 4
    assert not t.strained()
    slow = StrideTuner(60.0, 10, lo=1)
    slow.warmup([100.0])
    assert slow.stride == 10 and not slow.strained()  # 100 ms for 10 frames: it fits
    slow.update(400.0)
    assert slow.strained()  # the longest stride no longer fits: short of CPU
    assert StrideTuner(60.0, 20, lo=3).warmup([1.0]) == 3  # never below lo
    assert StrideTuner(60.0, 10).warmup([900.0]) == 10  # never above n_pred


def test_realtime_engine_tunes_its_stride_to_the_machine(tiny_model):
    rt = FactRuntime(tiny_model, threads=1, spin=False)
    eng = Engine(
        DemoSource("house", seed=5, realtime=True, bpm=120),
        rt,
        load_seed(),
        [],
        stride=0,
        stride_min=2,
    )
    eng.run(duration=2.0)
    # What the tuner chose is what runs, never below stride_min, and no more than the
    # slowest step it saw needs (the tiny model's step is far under a frame: 2, unless
    # this machine stalled).
    t = eng.tuner
    assert eng.stride_now() == eng.motion.stride == t.stride
    assert 2 <= t.stride <= max(2, t.affordable(max(t.times)))
    assert eng.motion.steps > 0 and len(t.times) == min(t.times.maxlen, eng.motion.steps + 5)
    # Every landed step's ask-to-land delay is on record, in audio frames: the show's
    # own timing, which an offline run can replay (`step_latency_draws`).
    lf = list(eng.stats.land_frames)
    assert 0 < len(lf) <= eng.motion.steps + 1
    assert min(lf) >= 0 and max(lf) < 60, lf  # (a tiny model's step: well under a second)


def test_offline_plays_a_live_runs_spread_of_step_latencies(tiny_model):
    """Offline with `step_latency_draws` each forecast lands after a latency drawn from a
    live run's record, seeded: one draw is a fixed latency exactly, a spread plays
    differently from either end of it, and the run repeats to the bit."""
    rt = FactRuntime(tiny_model)

    def take(fixed: int = 0, draws: list[int] | None = None) -> tuple[np.ndarray, Engine]:
        src = DemoSource("house", seed=5, realtime=False, seconds=6)
        eng = Engine(src, rt, load_seed(), [], stride=4)
        eng.step_latency_frames = fixed
        if draws is not None:
            eng.step_latency_draws = np.asarray(draws)
        rows: list[np.ndarray] = []
        eng.outputs.append(lambda pose, _e: rows.append(pose.positions.copy()))
        eng.run_offline()
        return np.array(rows), eng

    two, _ = take(fixed=2)
    six, _ = take(fixed=6)
    np.testing.assert_array_equal(take(draws=[2])[0], two)
    spread, eng = take(draws=[2, 6])
    assert eng.lead_frames() == 7  # asked as early as the slow draws need (p95 + 1)
    assert not np.array_equal(spread, two) and not np.array_equal(spread, six)
    np.testing.assert_array_equal(take(draws=[2, 6])[0], spread)


def test_offline_plays_a_live_runs_strides_step_by_step(tiny_model):
    """`stride_plan` (a live run's `stats.step_strides`) gives each offline step the
    stride of the live step of that number, with auto stride: one stride throughout is
    that fixed stride exactly; the live run's changes play differently."""
    rt = FactRuntime(tiny_model)

    def take(stride: int, plan: list[int] | None = None) -> tuple[np.ndarray, list[int]]:
        src = DemoSource("house", seed=5, realtime=False, seconds=6)
        eng = Engine(src, rt, load_seed(), [], stride=stride)
        eng.step_latency_frames = 2
        if plan is not None:
            eng.stride_plan = np.asarray(plan)
        rows: list[np.ndarray] = []
        used: list[int] = []
        eng.outputs.append(
            lambda pose, e: (rows.append(pose.positions.copy()), used.append(e.motion.stride))
        )
        eng.run_offline()
        return np.array(rows), used

    fixed, _ = take(3)
    np.testing.assert_array_equal(take(0, [3] * 500)[0], fixed)
    plan = [3] * 20 + [6] * 20 + [2]  # (then 2 to the end)
    changed, used = take(0, plan)
    assert not np.array_equal(changed, fixed)
    assert {3, 6, 2} <= set(used) and used[-1] == 2
