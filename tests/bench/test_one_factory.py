"""One way to build an engine: `bench dancer --set X` plays what `run --set X` plays.

The bench's takes (engine.offline.dance, as bench/dancer.py plays them) and the show's
engine (show.harness.open_engine, as `livedance run` and `render` open it) are built from
the config each command's own parser gives; offline, on the same music, they must dance
the same frames, and a setting must reach both (it changes the dance)."""

import numpy as np
import soundfile as sf

from livedance.audio.demo import DemoTrack
from livedance.cli import build_parser
from livedance.cli.common import load_cli_config
from livedance.engine.offline import dance, play
from livedance.model.defaults import load_seed, seed_names
from livedance.model.runtime import FactRuntime
from livedance.show.harness import open_engine

FRAMES = 4 * 60


def _cfg(*argv):
    return load_cli_config(build_parser().parse_args(list(argv)))


def _bench(model, audio, sets):
    cfg = _cfg("bench", "dancer", *sets)
    rt = FactRuntime(model)
    seeds = {n: load_seed(n) for n in seed_names()}
    seed = load_seed()[-rt.config.motion_frames :]
    return dance(
        rt, audio, seed, cfg, 48000, seeds=seeds, stride=cfg.model.stride, frames=FRAMES
    ).positions


def _run(model, wav, sets):
    cfg = _cfg("run", "--input", f"file:{wav}", *sets)
    eng, _osc = open_engine(cfg, f"file:{wav}", str(model), [], realtime=False)
    return play(eng, FRAMES).positions


def test_bench_dancer_plays_what_run_plays(tiny_model, tmp_path):
    audio = DemoTrack("house", seed=5).render(5)[0].astype(np.float32)
    wav = tmp_path / "music.wav"
    sf.write(wav, audio, 48000, subtype="FLOAT")
    sets = ["--set", "engine.groove=0", "--set", "model.stride=3"]
    bench, show = _bench(tiny_model, audio, sets), _run(tiny_model, wav, sets)
    assert bench.shape == show.shape == (FRAMES, 24, 3)
    np.testing.assert_array_equal(bench, show)
    # ... and the setting is played by both: the default groove dances other frames.
    other = _bench(tiny_model, audio, ["--set", "model.stride=3"])
    assert np.abs(other - bench).max() > 1e-3
    np.testing.assert_array_equal(other, _run(tiny_model, wav, ["--set", "model.stride=3"]))
