"""The audio commands of the `livedance` script, run as a user runs them."""

import json

import numpy as np
import pytest
import soundfile as sf
from helpers import run_cli as run

from livedance.audio.demo import DemoTrack


@pytest.fixture(scope="module")
def demo_wav(tmp_path_factory):
    tr = DemoTrack("house", seed=51, bpm=124)
    audio, beats = tr.render(15)
    f = tmp_path_factory.mktemp("cli") / "demo.wav"
    sf.write(f, audio, 48000)
    return f, beats


def test_beats_json(demo_wav):
    f, ref = demo_wav
    out = json.loads(run("beats", f, "--json").stdout)
    assert set(out) == {"tempo_bpm", "beats", "onsets"}
    assert out["tempo_bpm"] == pytest.approx(124, rel=0.02)
    beats = np.array(out["beats"])
    late = beats[beats > 5]
    assert len(late) > 15
    assert np.median(np.min(np.abs(late[:, None] - ref[None, :]), axis=1)) < 0.03
    assert len(out["onsets"]) > len(out["beats"])


def test_features_command_writes_frames(demo_wav, tmp_path):
    f, _ = demo_wav
    out = tmp_path / "f.npy"
    text = run("features", f, "--out", out, "--sample-rate", "44100").stdout
    feats = np.load(out)
    assert feats.shape == (15 * 60, 35) and np.isfinite(feats).all()
    assert "900 frames x 35 features" in text


def test_devices_lists_jack(jack_server):
    out = json.loads(run("devices", "--json").stdout)
    assert any(d["name"] == "system" for d in out["audio_inputs"])
    assert "system" in run("devices").stdout


def test_bad_audio_file_is_one_clear_line(tmp_path):
    f = tmp_path / "broken.mp3"
    f.write_bytes(b"ID3 this is not audio")
    proc = run("beats", f, check=False)
    assert proc.returncode == 3 and "broken.mp3: not a readable audio file" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bench_features_json_quick(shared_data):
    proc = run("bench", "features", "--json", "--quick", "--music", shared_data / "music")
    res = json.loads(proc.stdout)
    cost = res["feature_us_per_frame"]
    assert 0 < cost["p50"] <= cost["p99"]
    for name in ("livedance", "aubio", "librosa"):
        t = res["tracker"][name]
        assert 0 <= t["mean_F"] <= 1 and 0 <= t["mean_AMLt"] <= 1
        assert {"F", "CMLt", "AMLt"} <= set(t["clips"]["808_kick_120"])
    assert res["tracker"]["livedance"]["mean_F"] >= 0.9


def test_a_show_whose_file_ends_says_so_and_bad_files_are_refused(tmp_path, tiny_model):
    import soundfile as sf

    from livedance.audio.demo import DemoTrack

    short = tmp_path / "short.wav"
    sf.write(short, DemoTrack("house", seed=1).render(1.5)[0], 48000)
    proc = run(
        "run",
        "--input",
        f"file:{short}",
        "--model",
        tiny_model,
        "--no-window",
        "-q",
        "--duration",
        "20",
        "--set",
        "osc.control_port=0",
        check=False,
    )
    assert proc.returncode == 0 and "the input ended" in proc.stderr and "short.wav" in proc.stderr
    empty = tmp_path / "empty.wav"
    sf.write(empty, np.zeros(0, np.float32), 48000)
    slow = tmp_path / "onehertz.wav"
    sf.write(slow, np.zeros(10, np.float32), 1)
    for f, why in ((empty, "holds no audio"), (slow, "bad header (1 Hz")):
        for args in (
            ["beats", f],
            [
                "run",
                "--input",
                f"file:{f}",
                "--model",
                tiny_model,
                "--no-window",
                "-q",
                "--set",
                "osc.control_port=0",
            ],
        ):
            proc = run(*args, check=False)
            assert proc.returncode == 3 and why in proc.stderr and f.name in proc.stderr, (
                proc.stderr
            )
