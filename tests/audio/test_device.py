"""Live input through a real PortAudio device: the JACK dummy server (see conftest)."""

import time

import jack
import numpy as np
import pytest

from livedance.audio.device import (
    DeviceError,
    DeviceSource,
    find_input_device,
    list_input_devices,
)

SIGNAL = (
    0.4 * np.sin(np.arange(48000 * 6) * 0.013)
    + np.random.default_rng(0).uniform(-0.1, 0.1, 48000 * 6)
).astype(np.float32)


class Player:
    """An independent JACK client that plays SIGNAL into PortAudio's input port."""

    def __init__(self, name="ld_test_player"):
        self.client = jack.Client(name, no_start_server=True)
        self.port = self.client.outports.register("out")
        self.pos = 0

        @self.client.set_process_callback
        def process(frames):
            buf = self.port.get_array()
            chunk = SIGNAL[self.pos : self.pos + frames]
            buf[: len(chunk)] = chunk
            buf[len(chunk) :] = 0.0
            self.pos += frames

    def __enter__(self):
        self.client.activate()
        return self

    def connect_to_portaudio(self, channel=0):
        ins = [
            p
            for p in self.client.get_ports(is_input=True, is_audio=True)
            if not p.name.startswith("system:")
        ]
        assert ins, "the PortAudio client has no input ports"
        for p in ins:  # detach the automatic system:capture connections
            for src in self.client.get_all_connections(p):
                self.client.disconnect(src, p)
        target = sorted(ins, key=lambda p: p.name)[channel]
        self.client.connect(self.port, target)

    def __exit__(self, *exc):
        self.client.deactivate()
        self.client.close()


def exact_segments(got, sig, min_len=1024):
    """Lengths of stretches of `got` that equal a stretch of `sig` bit for bit."""
    segs, i = [], int(np.argmax(np.abs(got) > 0))
    while i < len(got) - min_len:
        where = np.flatnonzero(sig == got[i])
        if not len(where):
            i += 1
            continue
        j = where[0]
        m = min(len(got) - i, len(sig) - j)
        neq = np.flatnonzero(got[i : i + m] != sig[j : j + m])
        run = int(neq[0]) if len(neq) else m
        if run >= min_len:
            segs.append(run)
        i += max(run, 1)
    return segs


def test_devices_listed_and_found_by_name_or_index(jack_server):
    devices = list_input_devices()
    assert any(d.name == "system" and "JACK" in d.hostapi for d in devices)
    assert find_input_device("SYS").name == "system"  # case-insensitive substring
    idx = next(d.index for d in devices if d.name == "system")
    assert find_input_device(str(idx)).index == idx
    with pytest.raises(
        DeviceError, match=r"no input device matches 'Focusrite'; input devices: \[\d+\] sys"
    ):
        find_input_device("Focusrite")
    with pytest.raises(DeviceError, match="no input device with index 99"):
        find_input_device(99)


def test_loopback_signal_arrives_bit_exact(jack_server):
    src = DeviceSource("system", 48000, 256, channels=[1])
    with src, Player() as player:
        player.connect_to_portaudio(0)
        got = np.concatenate([src.read(800, timeout=2.0).copy() for _ in range(240)])
        status = src.status()
    assert not status.lost and status.bad_samples == 0
    assert src.latency_s >= 256 / 48000
    segs = exact_segments(got, SIGNAL)
    received = len(got) - int(np.argmax(np.abs(got) > 0))
    # The VM stalls now and then and the Python player can miss a JACK cycle; what
    # arrives is the signal itself, bit for bit, in long runs.
    assert max(segs) >= 48000 and sum(segs) >= 0.9 * received


def test_channel_selection_and_downmix(jack_server):
    with DeviceSource("system", 48000, 256, channels=[2]) as src, Player() as player:
        player.connect_to_portaudio(0)  # the signal goes into channel 1 only
        quiet = np.concatenate([src.read(800, timeout=2.0).copy() for _ in range(60)])
    assert np.abs(quiet).max() == 0.0
    with DeviceSource("system", 48000, 256) as src, Player() as player:
        player.connect_to_portaudio(0)
        mixed = np.concatenate([src.read(800, timeout=2.0).copy() for _ in range(60)])
    # Mono downmix of channel 1 = signal and channel 2 = silence: half the signal.
    assert np.abs(mixed).max() == pytest.approx(0.5 * np.abs(SIGNAL).max(), rel=0.05)
    with pytest.raises(DeviceError, match="has 2 input channels; channel 3"):
        DeviceSource("system", channels=[3]).start()


def test_device_loss_gives_silence_then_reopens_by_name(monkeypatch, start_jackd):
    """Really take the device away: kill the JACK server, then bring it back."""
    server = "livedance_loss"
    monkeypatch.setenv("JACK_DEFAULT_SERVER", server)
    jackd = start_jackd(server)
    deadline = time.monotonic() + 15  # PortAudio may need a moment after the server is up
    while not any(d.name == "system" for d in list_input_devices()):
        assert time.monotonic() < deadline, "PortAudio does not see the new JACK server"
        time.sleep(0.2)
    src = DeviceSource("system", 48000, 256, loss_timeout=0.3, reopen_interval=0.3)
    try:
        src.start()
        for _ in range(30):
            assert src.read(800, timeout=2.0) is not None
        assert not src.status().lost
        jackd.terminate()  # the server goes away under the stream
        jackd.wait()
        t0 = time.monotonic()
        frames_while_lost = 0
        while time.monotonic() - t0 < 3.0:
            block = src.read(800)
            assert block is not None and np.isfinite(block).all()
            if src.status().lost:
                frames_while_lost += 1
                assert not block.any()  # silence, delivered on time
        assert src.status().lost and "lost" in src.status().message
        assert frames_while_lost >= 60  # downstream kept running (~1 s at 60 hops/s)
        pos_before = src.position
        jackd = start_jackd(server)
        t0 = time.monotonic()
        while src.status().lost:
            src.read(800)
            assert time.monotonic() - t0 < 20, "the device was not reopened"
        assert src.reopen_count == 1 and "reopened" in src.status().message
        for _ in range(30):
            src.read(800, timeout=2.0)
        assert src.position > pos_before  # the sample clock never went back
    finally:
        src.stop()
        jackd.terminate()  # SIGTERM: jackd unregisters (killed servers leak JACK's slots)
        jackd.wait()
