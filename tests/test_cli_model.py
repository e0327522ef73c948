"""train -> export -> render -> eval through the `livedance` script, and bench model."""

import json
import os

import numpy as np
import pytest
import soundfile as sf
from helpers import run_cli as run

from livedance.audio.demo import DemoTrack
from livedance.motion.files import load_motion
from livedance.motion.npzfile import load_npz, save_npz


@pytest.fixture(scope="module")
def trained(tmp_path_factory, cmu_bvh_files):
    d = tmp_path_factory.mktemp("cli_model")
    data = d / "pairs"
    data.mkdir()
    for i, f in enumerate(cmu_bvh_files[2:4]):
        m = load_motion(f).slice(0, 200)
        save_npz(m, data / f"{f.stem}.npz")
        sf.write(
            data / f"{f.stem}.wav", DemoTrack("disco", seed=i, bpm=120).render(m.duration)[0], 48000
        )
    run(
        "train",
        "--data",
        data,
        "--config",
        "tiny",
        "--out",
        d / "run",
        "--steps",
        "30",
        "--val-every",
        "10",
        "--batch-size",
        "4",
        "-q",
    )
    out = run("export", d / "run", "--out", d / "model.onnx", "--int8").stdout
    assert "model.int8.onnx" in out
    return d


def test_export_metadata_visible_in_info(trained):
    info = json.loads(run("info", trained / "model.onnx", "--json").stdout)
    assert info["preset"] == "tiny" and info["alignment"] == "causal" and info["fps"] == 60
    assert info["precision"] == "fp32" and info["steps"] == 30


@pytest.mark.parametrize("fmt,stride,alignment", [("npz", 1, "causal"), ("bvh", 4, "paper")])
def test_render_paper_loop_music_to_motion(trained, tmp_path, fmt, stride, alignment):
    music = tmp_path / "m.wav"
    sf.write(music, DemoTrack("house", seed=9).render(3.0)[0], 48000)
    out = tmp_path / f"dance.{fmt}"
    proc = run(
        "render",
        music,
        "--model",
        trained / "model.onnx",
        "--out",
        out,
        "--stride",
        str(stride),
        "--alignment",
        alignment,
        "--paper-loop",
        "--seed-motion",
        trained / "pairs" / next(p.name for p in (trained / "pairs").glob("*.npz")),
    )
    assert "paper loop" in proc.stdout
    motion = load_motion(out)
    assert len(motion) == pytest.approx(180, abs=1) and np.isfinite(motion.joints()).all()


def test_render_plays_what_the_live_engine_plays(trained, tmp_path):
    """`render` and the live engine running the same file as fast as possible produce the
    same motion (beat sync, stride, crossfades, leash and all)."""
    from livedance.config import Config
    from livedance.engine.offline import play
    from livedance.show.harness import open_engine

    music = tmp_path / "m.wav"
    sf.write(music, DemoTrack("funk", seed=4, bpm=104).render(6.0)[0], 48000)
    out = tmp_path / "dance.npz"
    proc = run(
        "render", music, "--model", trained / "model.onnx", "--out", out, "--stride", "4",
        "--step-latency", "50",
    )  # fmt: skip
    assert "as played live: stride 4, forecasts landing 50 ms" in proc.stdout
    assert "beat sync on" in proc.stdout
    rendered = load_npz(out).joints()
    cfg = Config()
    cfg.model.stride = 4
    eng, osc = open_engine(cfg, f"file:{music}", str(trained / "model.onnx"), [], realtime=False)
    osc.close()
    eng.step_latency_frames = 3  # 50 ms at 60 FPS, rounded up
    live = play(eng).positions
    assert rendered.shape == live.shape == (360, 24, 3)
    assert np.abs(rendered - live).max() < 1e-3
    # Not the paper loop: that is a different dance.
    run(
        "render",
        music,
        "--model",
        trained / "model.onnx",
        "--out",
        tmp_path / "p.npz",
        "--paper-loop",
    )
    assert np.abs(load_npz(tmp_path / "p.npz").joints() - live).max() > 0.01


@pytest.mark.requires("egl")
def test_render_reads_at_the_configured_sample_rate(trained, tmp_path):
    """[audio] sample_rate reaches every reader of `render`: the engine's source and
    features (a 44.1 kHz hop is 735 samples), the beat accents of --video and the paper
    loop; at the default 48 kHz the same file is resampled and renders as many frames."""
    from livedance.config import Config
    from livedance.show.harness import open_engine

    music = tmp_path / "m44.wav"
    sf.write(music, DemoTrack("house", seed=3, sample_rate=44100).render(3.0)[0], 44100)
    cfg = Config()
    cfg.audio.sample_rate = 44100
    eng, osc = open_engine(cfg, f"file:{music}", str(trained / "model.onnx"), [], realtime=False)
    osc.close()
    assert eng.source.sample_rate == 44100 and eng.ex.hop == 735
    model = trained / "model.onnx"
    for extra in ([], ["--paper-loop"]):
        out = tmp_path / f"d{len(extra)}.npz"
        run(
            "render", music, "--model", model, "--out", out, "--video", tmp_path / f"v{len(extra)}",
            "--size", "160x90", "--set", "audio.sample_rate=44100", "--duration", "2",
            "--step-latency", "30", *extra,
        )  # fmt: skip
        assert len(load_npz(out)) == 120
        assert len(list((tmp_path / f"v{len(extra)}").glob("*.png"))) == 120
    run(
        "render", music, "--model", model, "--out", tmp_path / "d48.npz", "--duration", "2",
        "--step-latency", "30",
    )  # fmt: skip
    assert len(load_npz(tmp_path / "d48.npz")) == 120


def test_render_errors(trained, tmp_path):
    short = tmp_path / "short.wav"
    sf.write(short, np.zeros(4800, np.float32), 48000)
    proc = run(
        "render",
        short,
        "--model",
        trained / "model.onnx",
        "--out",
        tmp_path / "x.npz",
        "--paper-loop",
        check=False,
    )
    assert proc.returncode == 3 and "shorter than one model window" in proc.stderr
    proc = run(
        "render",
        short,
        "--model",
        trained / "model.onnx",
        "--out",
        tmp_path / "x.npz",
        "--duration",
        "-1",
        check=False,
    )
    assert proc.returncode == 2 and "--duration -1" in proc.stderr
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"nope")
    proc = run("render", short, "--model", bad, "--out", tmp_path / "x.npz", check=False)
    assert proc.returncode == 3 and "not a loadable ONNX model" in proc.stderr
    proc = run("export", tmp_path, "--out", tmp_path / "m.onnx", check=False)
    assert proc.returncode == 3 and "no such checkpoint" in proc.stderr
    assert not (tmp_path / "m.onnx").exists()


def test_eval_cli(trained, tmp_path):
    gen, real = tmp_path / "gen", trained / "pairs"
    gen.mkdir()
    for p in real.glob("*.npz"):
        m = load_npz(p)
        save_npz(m.slice(0, 150), gen / p.name)
    res = json.loads(
        run("eval", "--generated", gen, "--real", real, "--music", real, "--json").stdout
    )
    assert {"FID_k", "FID_g", "Dist_k", "Dist_g", "BeatAlign"} <= set(res)
    assert 0 <= res["BeatAlign"]["motion_to_music"] <= 1


def test_bench_model_json(bench_model_quick):
    res = json.loads(bench_model_quick.stdout)  # `bench model --preset tiny --quick --json`
    r = res["presets"]["tiny"]
    assert set(r["step_ms"]) == {"onnx_fp32", "onnx_int8", "torch_eager"}
    assert set(r["max_fps"]) == {str(k) for k in range(1, 11)}  # every stride of n_pred 10
    assert r["params"] > 0 and r["weights_mb"]["int8"] < r["weights_mb"]["fp32"]
    fits = [int(k) for k, v in r["max_fps"].items() if v >= 60.0]
    assert r["realtime_stride"] == (min(fits) if fits else None)


def test_bench_engine_json(jack_server, tiny_model):
    res = json.loads(
        run("bench", "engine", "--model", tiny_model, "--seconds", "4", "--json").stdout
    )
    r = res["realtime"]
    assert {
        "fps",
        "tick_ms",
        "jitter_ms_p99",
        "dropped_ticks",
        "model_step_ms",
        "cpu_percent",
        "rss_mb",
        "audio_to_osc_ms",
    } <= set(r)
    # Figures are the benchmark's business; the test checks the run happened end to end:
    # ticks were emitted and clicks played into the real input came out as OSC onsets.
    assert r["fps"] > 0 and r["tick_ms"]["p50"] > 0
    assert int(r["clicks_detected"].split("/")[0]) > 0 and r["audio_to_osc_ms"]["p50"] > 0
    assert res["offline"]["fps"] > 0
    # The step alone beside the step in the show; the strides played, tick by tick; the
    # CPU of each engine thread (the model's own thread did the steps).
    assert r["model_step_alone_ms"]["p50"] > 0 and r["step_in_show_over_alone"] > 0
    assert sum(r["stride_histogram"].values()) == pytest.approx(r["fps"] * 4, rel=0.1)
    cpu = r["cpu_percent_per_thread"]
    assert {"audio", "model", "tick"} <= set(cpu) and cpu["model"] > 0


def test_bench_engine_with_the_window_open(jack_server, tiny_model, x_display, tmp_path):
    """`bench engine --window`: the same run with the projection window open (Xvfb): the
    window drew frames, the ticks kept coming, and --set reached the engine."""
    env = dict(os.environ, DISPLAY=x_display, XDG_CONFIG_HOME=str(tmp_path))
    res = json.loads(
        run(
            "bench", "engine", "--model", tiny_model, "--seconds", "4", "--json", "--window",
            "--set", "render.width=640", "--set", "render.height=360",
            "--set", "engine.groove=0.2", env=env,
        ).stdout
    )  # fmt: skip
    r = res["realtime"]
    assert r["window"]["size"] == [640, 360] and r["window"]["fps"] > 5
    assert r["fps"] > 30 and r["groove"] == 0.2


def test_demo_and_run_commands(tiny_model):
    proc = run(
        "demo",
        "--model",
        tiny_model,
        "--duration",
        "2",
        "--osc",
        "127.0.0.1:9477",
        "-q",
        "--set",
        "osc.control_port=0",
    )
    assert "stopped after" in proc.stdout
    proc = run(
        "run",
        "--input",
        "demo:funk",
        "--model",
        tiny_model,
        "--duration",
        "1.5",
        "--osc",
        "127.0.0.1:9478/td",
        "-q",
        "--set",
        "osc.control_port=0",
    )
    assert "dropped" in proc.stdout
    proc = run(
        "run",
        "--input",
        "Nonexistent Interface",
        "--model",
        tiny_model,
        "--duration",
        "1",
        "-q",
        "--set",
        "osc.control_port=0",
        check=False,
    )
    assert proc.returncode == 1 and "no input device matches" in proc.stderr
