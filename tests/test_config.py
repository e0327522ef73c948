import dataclasses
from pathlib import Path

import pytest

from livedance.config import Config, apply_overrides, load_config, to_toml
from livedance.errors import ConfigError

REPO_CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_default_toml_equals_builtin_defaults():
    assert load_config(REPO_CONFIGS / "default.toml") == Config()
    text = (REPO_CONFIGS / "default.toml").read_text()
    for section in (
        "audio",
        "features",
        "model",
        "engine",
        "output",
        "osc",
        "render",
        "midi",
        "tempo",
        "record",
    ):
        assert f"[{section}]" in text


def test_to_toml_round_trips(tmp_path):
    cfg = Config()
    cfg.audio.device = 'Focusrite "USB"'
    cfg.osc.targets = ["10.0.0.2:7000:td", "127.0.0.1:9000"]
    (tmp_path / "c.toml").write_text(to_toml(cfg))
    assert load_config(tmp_path / "c.toml") == cfg


@pytest.mark.parametrize(
    "body,match",
    [
        ("[audio]\nsample_rte = 48000\n", r"\[audio\] unknown key 'sample_rte'; keys are source"),
        ("[audoi]\n", r"unknown section \[audoi\]"),
        (
            '[audio]\nsample_rate = "fast"\n',
            r"\[audio\] sample_rate: expected an integer from "
            r"16000 to 192000, got 'fast'",
        ),
        ("[audio]\nsample_rate = 1000\n", r"sample_rate: expected an integer from 16000"),
        ("[engine]\nlatency_offset_ms = true\n", "expected a number"),
        ('[model]\nprovider = "tpu"\n', r"expected one of \"auto\", \"cpu\""),
        ('[audio]\nchannels = [1, "x"]\n', "expected a list of integers"),
        ("[features]\ntempo_min_bpm = 100\n", "at most half of tempo_max_bpm"),
        ("[audio]\nsample_rate = 44000\n", "multiple of"),
        ("[render]\nkeystone = [0.0]\n", "expected 8 numbers"),
        ("[audio\n", "not valid TOML"),
    ],
)
def test_bad_config_names_file_key_and_expectation(tmp_path, body, match):
    f = tmp_path / "bad.toml"
    f.write_text(body)
    with pytest.raises(ConfigError, match=match) as err:
        load_config(f)
    assert str(f) in str(err.value)


def test_int_accepted_for_float_and_missing_file(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[engine]\nlatency_offset_ms = -12\n")
    assert load_config(f).engine.latency_offset_ms == -12.0
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "missing.toml")


def test_overrides_apply_and_validate():
    cfg = apply_overrides(
        Config(),
        [
            "audio.sample_rate=44100",
            "osc.targets=['1.2.3.4:1']",
            "audio.device=Scarlett 2i2",
            "render.hud=true",
        ],
    )
    assert cfg.audio.sample_rate == 44100 and cfg.osc.targets == ["1.2.3.4:1"]
    assert cfg.audio.device == "Scarlett 2i2" and cfg.render.hud is True
    with pytest.raises(ConfigError, match="command line: \\[features\\] fps"):
        apply_overrides(Config(), ["features.fps=0"])
    with pytest.raises(ConfigError, match="section.key=value"):
        apply_overrides(Config(), ["fps=60"])


def test_every_field_documented():
    for sec in dataclasses.fields(Config):
        for f in dataclasses.fields(getattr(Config(), sec.name)):
            assert f.metadata.get("help"), f"{sec.name}.{f.name} has no help text"


def test_unreadable_configs_and_mappings_are_clear_errors(tmp_path):
    from livedance.control.mapping import load_mapping
    from livedance.errors import ConfigError

    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"[engine]\n# caf\xe9\nenergy = 1.0\n")
    with pytest.raises(ConfigError, match="latin.toml: config file is not UTF-8"):
        load_config(latin)
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError, match="deep.toml: not valid TOML"):
        load_config(deep)
    with pytest.raises(ConfigError, match="latin.toml: MIDI mapping is not UTF-8"):
        load_mapping(latin)
    cc = tmp_path / "cc.toml"
    cc.write_text("cc = [1, 2]\n")
    with pytest.raises(ConfigError, match=r"cc.toml: 'cc' must be \[\[cc\]\] tables"):
        load_mapping(cc)


def test_a_setting_has_one_range_wherever_it_is_set():
    # The same number set from the config and live (OSC, MIDI) is bounded the same way.
    from livedance.control.params import PARAMS

    cfg_fields = {
        f.name: f
        for sec in dataclasses.fields(Config)
        for f in dataclasses.fields(getattr(Config(), sec.name))
    }
    shared = [n for n, p in PARAMS.items() if p.kind in ("float", "int") and n in cfg_fields]
    assert {"energy", "latency_offset_ms", "dimmer", "trail_length"} <= set(shared)
    for name in shared:
        lo, hi = cfg_fields[name].metadata["range"]
        assert (lo, hi) == (PARAMS[name].lo, PARAMS[name].hi), name


def test_removed_settings_say_what_replaced_them(tmp_path):
    for body, match in (
        (
            "[engine]\nfps = 60\n",
            r"\[engine\] fps is no longer a setting: "
            r"the engine runs at \[features\] fps",
        ),
        ("[features]\nwindow_frames = 240\n", "the model's own"),
    ):
        (tmp_path / "c.toml").write_text(body)
        with pytest.raises(ConfigError, match=match):
            load_config(tmp_path / "c.toml")


def test_engine_tracker_uses_the_configured_tempo_range(tiny_model):
    from livedance.show.harness import open_engine

    cfg = apply_overrides(Config(), ["features.tempo_min_bpm=100", "features.tempo_max_bpm=200"])
    eng, osc = open_engine(cfg, "demo", str(tiny_model), [], realtime=False)
    try:
        bpms = eng.ex.tracker.bpms
        assert bpms[0] == 100 and bpms[-1] == 200
    finally:
        osc.close()
        eng.source.stop()


def test_engine_takes_the_configured_crossfade_length(tiny_model):
    from livedance.show.harness import open_engine

    for value in (0, 16):
        cfg = apply_overrides(Config(), [f"engine.crossfade_frames={value}"])
        eng, osc = open_engine(cfg, "demo", str(tiny_model), [], realtime=False)
        try:
            assert eng.motion.crossfade_frames == value
        finally:
            osc.close()
            eng.source.stop()
    with pytest.raises(ConfigError, match="crossfade_frames"):
        apply_overrides(Config(), ["engine.crossfade_frames=99"])


def test_audio_channels_are_checked_with_the_config(tmp_path):
    # [0, -3] used to pass and fail later, when a source opened.
    for bad, got in (("[0, -3]", "got 0"), ("[1, -3]", "got -3"), ("[2000]", "got 2000")):
        with pytest.raises(ConfigError, match=f"channels: expected a list of integers.*{got}"):
            apply_overrides(Config(), [f"audio.channels={bad}"])
    (tmp_path / "c.toml").write_text("[audio]\nchannels = [0, -3]\n")
    with pytest.raises(ConfigError, match=r"c.toml: \[audio\] channels"):
        load_config(tmp_path / "c.toml")
    assert apply_overrides(Config(), ["audio.channels=[1, 2]"]).audio.channels == [1, 2]


def test_crew_dancer_tables_load_override_and_round_trip(tmp_path):
    from livedance.errors import ConfigError

    p = tmp_path / "crew.toml"
    p.write_text('[crew]\ndancers = 3\n[crew.dancer.2]\nstyle = "salsa"\nenergy = 0.5\n')
    cfg = load_config(p)
    assert cfg.crew.of(2).style == "salsa" and cfg.crew.of(2).energy == 0.5
    assert cfg.crew.of(3).style == ""  # no table: the show's
    apply_overrides(cfg, ["crew.dancer.3.vigour=1.5"])
    assert cfg.crew.of(3).vigour == 1.5
    (tmp_path / "again.toml").write_text(to_toml(cfg))
    assert load_config(tmp_path / "again.toml") == cfg
    for bad, says in [
        ("crew.dancer.9.style=salsa", r"\[crew.dancer.9\]: dancers are numbered 1 to 8"),
        ("crew.dancer.2.colour=red", r"\[crew.dancer.2\] unknown key 'colour'"),
        ("crew.dancer.2.energy=5", r"\[crew.dancer.2\] energy: expected a number from 0 to 2"),
        ("crew.dancer.2=1", r"expected crew.dancer.K.key=value"),
    ]:
        with pytest.raises(ConfigError, match=says):
            apply_overrides(load_config(p), [bad])
    with pytest.raises(ConfigError, match=r"\[crew.dancer.2\]: the crew has 1 dancer"):
        apply_overrides(Config(), ["crew.dancer.2.style=salsa"])
