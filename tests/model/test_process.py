"""The model step in a process of its own ([model] process = true): it predicts what the
in-process runtime predicts, and a killed model process is restarted while the show goes
on (the tick never waits on it; the pose holds until the new process is back)."""

import os
import signal
import threading
import time

import numpy as np
import pytest

from livedance.audio.demo import DemoSource
from livedance.config import Config
from livedance.engine.build import build_engine
from livedance.model.defaults import DEFAULT_MODEL, default_model_path, load_seed
from livedance.model.process import ModelUnavailable, ProcessRuntime, open_runtime
from livedance.model.runtime import FactRuntime


def test_the_process_runtime_predicts_what_the_runtime_predicts():
    path = default_model_path()
    local, remote = FactRuntime(path), ProcessRuntime(path)
    try:
        cfg = local.config
        rng = np.random.default_rng(0)
        motion = load_seed()[-cfg.motion_frames :]
        audio = rng.normal(size=(cfg.audio_frames, cfg.audio_dim)).astype(np.float32)
        for style, vigour in (("modern", 0.0), ("salsa", 2.0)):
            for rt in (local, remote):
                rt.set_style(style)
                rt.set_vigour(vigour)
            np.testing.assert_array_equal(
                remote.predict(motion, audio), local.predict(motion, audio)
            )
        assert remote.styles == local.styles and remote.style == "salsa"
        with pytest.raises(Exception, match="knows modern, salsa"):
            remote.set_style("tango")
        # A crew's batched step: a style and a vigour per dancer, one music window.
        many = np.stack([motion, motion[::-1].copy(), motion])
        styles, vigours = ["modern", "salsa", "salsa"], [0.0, 1.0, 2.0]
        got = remote.predict_many(many, audio, styles, vigours)
        np.testing.assert_array_equal(got, local.predict_many(many, audio, styles, vigours))
        assert got.shape == (3, cfg.n_pred, cfg.motion_dim)
        # In the fp32 model a batch row is that row alone (int8's dynamic quantisation
        # scales by the whole batch: rows differ by its tolerance).
        fp32 = FactRuntime(DEFAULT_MODEL)
        fp32.set_style("salsa")
        fp32.set_vigour(2.0)
        row = fp32.predict_many(many, audio, styles, vigours)[2]
        np.testing.assert_allclose(row, fp32.predict(motion, audio), atol=1e-4)
        assert not np.allclose(got[0], got[2], atol=1e-3)  # another style and vigour
        with pytest.raises(Exception, match="knows modern, salsa"):
            remote.predict_many(many, audio, ["modern", "tango", "salsa"], vigours)
        with pytest.raises(Exception, match="a crew step takes 1 to 8 dancers, got 9"):
            remote.predict_many(np.repeat(motion[None], 9, 0), audio)
    finally:
        remote.close()
    assert not remote.alive


def test_a_killed_model_process_is_restarted_and_the_show_goes_on(tmp_path):
    """SIGKILL the model process 2 s into a real-time show: the ticks keep coming on time,
    the steps in between say the model is unavailable (no re-seed: nothing was wrong with
    the dance), a new process starts, and forecasts land again after it."""
    cfg = Config()
    cfg.model.process = True
    cfg.model.stride = 6
    rt = open_runtime(cfg.model, default_model_path())
    assert isinstance(rt, ProcessRuntime)
    src = DemoSource("house", seed=4, realtime=True, seconds=12, bpm=122)
    eng = build_engine(cfg, src, rt, load_seed())
    steps_at: dict[str, int] = {}

    def kill() -> None:
        time.sleep(2.0)
        steps_at["before"] = eng.motion.steps
        os.kill(rt.pid, signal.SIGKILL)

    threading.Thread(target=kill, daemon=True).start()
    try:
        eng.run(duration=7.0)
    finally:
        rt.close()
    st = eng.stats
    assert rt.restarts == 1 and st.model_unavailable >= 1
    assert st.step_errors == 0 and st.revivals == 0
    assert eng.motion.steps > steps_at["before"] + 10  # forecasts landed again after it
    assert st.ticks >= 0.97 * 7 * 60
    assert st.dropped_ticks == 0, st.dropped_ticks
    with pytest.raises(ModelUnavailable):
        rt.predict(eng.motion.history, np.zeros((240, 35), np.float32))
