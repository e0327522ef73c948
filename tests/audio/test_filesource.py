import time

import numpy as np
import pytest
import soundfile as sf

from livedance.audio.filesource import FileSource, read_audio
from livedance.errors import InputError
from livedance.info import describe_file


def drain(src, hop=800):
    out = []
    while (block := src.read(hop)) is not None:
        out.append(block.copy())
    return np.concatenate(out)


def tone(rate, seconds=1.0, freq=440.0, channels=1):
    t = np.arange(int(rate * seconds)) / rate
    x = 0.5 * np.sin(2 * np.pi * freq * t)
    return np.stack([x * (c + 1) / channels for c in range(channels)], axis=1).astype(np.float32)


def peak_hz(x, rate):
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    return np.argmax(spec) * rate / len(x)


@pytest.mark.parametrize("rate", [22050, 32000, 44100, 48000, 88200, 96000])
def test_any_rate_is_resampled_to_the_engine_rate(tmp_path, rate):
    f = tmp_path / f"t{rate}.wav"
    sf.write(f, tone(rate, 1.0, 1000.0), rate)
    x = read_audio(f, 48000)
    assert abs(len(x) - 48000) <= 800  # whole hops
    assert abs(peak_hz(x[:48000], 48000) - 1000.0) < 3.0
    assert np.abs(x[2000:46000]).max() == pytest.approx(0.5, abs=0.01)


@pytest.mark.parametrize("fmt,ext", [("FLAC", "flac"), ("OGG", "ogg"), ("WAV", "wav")])
def test_formats_decode(tmp_path, fmt, ext):
    f = tmp_path / f"t.{ext}"
    sf.write(f, tone(44100, 0.5), 44100, format=fmt)
    x = read_audio(f, 48000)
    assert abs(peak_hz(x[:20000], 48000) - 440) < 5


def test_shared_mp3_and_ogg_decode(shared_data):
    mp3 = read_audio(shared_data / "music" / "808kick120bpm.mp3", 48000)
    assert abs(len(mp3) / 48000 - 10.0) < 0.05 and np.isfinite(mp3).all()
    ogg = read_audio(shared_data / "music" / "sorohanro_-_solo-trumpet-06.ogg", 48000)
    assert len(ogg) > 4 * 48000 and np.abs(ogg).max() > 0.1


def test_multichannel_downmix_and_channel_selection(tmp_path):
    data = np.zeros((48000, 4), dtype=np.float32)
    data[:, 0] = 0.4
    data[:, 2] = -0.2
    f = tmp_path / "quad.wav"
    sf.write(f, data, 48000, subtype="FLOAT")
    with FileSource(f, 48000) as src:
        assert np.allclose(src.read(800), (0.4 - 0.2) / 4)
    with FileSource(f, 48000, channels=[1, 3]) as src:
        assert np.allclose(src.read(800), 0.1)
    with pytest.raises(InputError, match="channel 5 does not exist"):
        FileSource(f, 48000, channels=[5])


def test_realtime_and_fast_give_identical_frames(tmp_path):
    f = tmp_path / "t.wav"
    sf.write(
        f,
        tone(44100, 1.0) + np.random.default_rng(0).normal(0, 0.01, (44100, 1)).astype(np.float32),
        44100,
    )

    def frames(realtime):
        with FileSource(f, 48000, realtime=realtime) as src:
            out = []
            t0 = time.monotonic()
            while (b := src.read(800)) is not None:
                out.append(b.copy())
            return np.concatenate(out), time.monotonic() - t0

    fast, t_fast = frames(False)
    real, t_real = frames(True)
    assert np.array_equal(fast, real)
    assert t_real > 0.8 and t_fast < t_real  # paced by the sample clock


def test_nan_inf_samples_are_zeroed_and_counted(tmp_path):
    data = tone(48000, 0.2)
    data[100:110] = np.nan
    data[500] = np.inf
    f = tmp_path / "bad.wav"
    sf.write(f, data, 48000, subtype="FLOAT")
    with FileSource(f, 48000) as src:
        out = drain(src)
    assert np.isfinite(out).all()
    assert out[100:110].max() == 0.0


def test_truncated_file_plays_what_is_there(tmp_path):
    f = tmp_path / "full.flac"
    sf.write(f, tone(48000, 3.0), 48000, format="FLAC")
    cut = tmp_path / "cut.flac"
    cut.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    x = read_audio(cut, 48000)
    assert 0.5 * 48000 < len(x) < 2.5 * 48000 and np.isfinite(x).all()


def test_unsupported_and_missing_files_are_clear_errors(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("not audio")
    with pytest.raises(InputError, match="notes.txt: not a readable audio file"):
        FileSource(f)
    with pytest.raises(InputError, match="no such file"):
        FileSource(tmp_path / "gone.wav")


def test_garbage_that_looks_like_mp3_is_not_called_missing(tmp_path):
    # libsndfile says "File does not exist" of this (it takes it for a broken MP3).
    f = tmp_path / "garbage.wav"
    f.write_bytes(b"\xff\xfb" + np.random.default_rng(2).bytes(3000))
    with pytest.raises(sf.LibsndfileError, match="does not exist"):
        sf.SoundFile(str(f))
    for open_it in (FileSource, describe_file):
        with pytest.raises(InputError) as exc:
            open_it(f)
        msg = str(exc.value)
        assert msg.startswith(f"{f}: not a readable audio file (")
        assert "exist" not in msg and "Error opening" not in msg and len(msg) < 300
