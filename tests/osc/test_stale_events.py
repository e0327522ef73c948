"""Events after a stall: a show stopped for 3 s (SIGSTOP) and continued (SIGCONT) catches
up on the audio that waited; the beats, onsets and levels found in that backlog are
stale and are dropped, as stale ticks are, instead of a burst (was: 7 beats in 0.36 s
and ~210 levels in 0.5 s). Counted by a real UDP receiver; the StaleClock on its own
with a made-up clock."""

import os
import signal
import socket
import time

from helpers import livedance_cmd
from udp_peer import UdpPeer

from livedance.osc.output import StaleClock


def test_stale_clock_drops_a_backlog_and_takes_a_lasting_shift_as_normal():
    wall = [0.0]
    sc = StaleClock(clock=lambda: wall[0])
    hop = 1 / 60
    audio = 0.0
    late = []
    for _ in range(120):  # real time: 2 s, never late
        wall[0] += hop
        audio += hop
        late.append(sc.late(audio))
    assert max(late) < 1e-9
    wall[0] += 3.0  # a 3 s stall; the reader then catches up at 20x real time
    caught = []
    for _ in range(180):
        wall[0] += hop / 20
        audio += hop
        caught.append(sc.late(audio))
    assert caught[0] > 2.9 and sum(x > 0.15 for x in caught) > 150  # the backlog is late
    # A lasting shift (a device that dropped 1 s of audio): late at first, normal soon.
    wall[0] += 1.0
    shifted = []
    for _ in range(60):
        wall[0] += hop
        audio += hop
        shifted.append(sc.late(audio))
    assert shifted[0] > 0.9 and max(shifted[-20:]) < 1e-9


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_no_event_burst_after_sigstop_and_sigcont(tiny_model):
    import subprocess

    peer = UdpPeer()
    show = subprocess.Popen(
        livedance_cmd(
            "run",
            "--input",
            "demo:house",
            "--model",
            tiny_model,
            "--no-window",
            "-q",
            "--duration",
            "14",
            "--osc",
            f"127.0.0.1:{peer.port}/core",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        t0 = time.monotonic()
        while not peer.messages(address="/livedance/beat") and time.monotonic() - t0 < 60:
            time.sleep(0.1)
        time.sleep(2.0)
        os.kill(show.pid, signal.SIGSTOP)
        time.sleep(3.0)
        resumed = time.monotonic()
        os.kill(show.pid, signal.SIGCONT)
        time.sleep(2.0)
        before = peer.messages(since=resumed - 2.5, address="/livedance/beat")
        # Seen what we came for: Ctrl-C ends the show (exit 0, as on time) instead of
        # waiting out its 14 s.
        if show.poll() is None:
            show.send_signal(signal.SIGINT)
        out, err = show.communicate(timeout=60)
    finally:
        if show.poll() is None:
            show.kill()
        peer.close()
    assert show.returncode == 0, err[-2000:]
    after = [t for t, d in zip(peer.times, peer.data, strict=True) if t >= resumed]
    assert after, "nothing arrived after SIGCONT"

    def count(address: str, lo: float, hi: float) -> int:
        return sum(
            1
            for t, d in zip(peer.times, peer.data, strict=True)
            if lo <= t < hi and address.encode() + b"\0" in d[: len(address) + 4]
        )

    beats = count("/livedance/beat", resumed, resumed + 0.5)
    rms = count("/livedance/audio/rms", resumed, resumed + 0.5)
    print(f"in the 0.5 s after SIGCONT: {beats} beats, {rms} levels; before: {len(before)}")
    # Real time is 30 levels and 1-2 beats in 0.5 s (house at ~125 BPM): no burst.
    assert beats <= 2 and rms <= 45
    assert "stale" in err  # said once, not a line per event
    assert err.count("stale") <= 5
