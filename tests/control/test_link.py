"""Ableton Link as the tempo source, against a real second Link peer in this process
(Link finds peers over the machine's own network stack, as two apps on a laptop do)."""

import signal
import time

import link as ableton_link
import pytest
from helpers import livedance_cmd, wait_until

from livedance.control.link import LinkTempo


@pytest.fixture
def peer():
    p = ableton_link.Link(128.0)
    p.enabled = True
    yield p
    p.enabled = False


def set_tempo(p, bpm):
    s = p.captureAppSessionState()
    s.setTempo(bpm, p.clock().micros())
    p.commitAppSessionState(s)


def test_follows_the_session_tempo_beats_and_bar(peer):
    said = []
    lt = LinkTempo(quantum=4, say=said.append).start()
    try:
        assert wait_until(lambda: lt.active), "no Link peer found"
        assert any("peer" in m for m in said)
        # Joining merges the two timelines into one (which tempo wins is Link's choice).
        assert wait_until(lambda: abs(lt.bpm - peer.captureAppSessionState().tempo()) < 0.01)
        set_tempo(peer, 100.0)
        assert wait_until(lambda: abs(lt.bpm - 100.0) < 0.01)
        # Beats at the session's tempo, one per 0.6 s, and its bar position.
        lt.take_beats()
        t0, beats, seen = time.monotonic(), 0, set()
        while time.monotonic() - t0 < 3.0:
            n = lt.take_beats()
            assert n in (0, 1)
            if n:
                beats += 1
                seen.add(lt.beat_in_bar)
            assert 0.0 <= lt.phase() < 1.0
            time.sleep(1 / 60)
        assert 4 <= beats <= 6 and seen == {1, 2, 3, 4}
        # Our phase matches the peer's own view of the session.
        s = peer.captureAppSessionState()
        theirs = s.phaseAtTime(peer.clock().micros(), 1.0)
        assert abs((lt.phase() - theirs + 0.5) % 1.0 - 0.5) < 0.05
        # The peer leaves: the source lapses (the engine falls back to its tracker).
        peer.enabled = False
        assert wait_until(lambda: not lt.active)
        assert "no peers" in said[-1]
    finally:
        lt.close()


def test_publish_leads_the_session_tempo_from_the_tracker(peer):
    tracked = [93.0]
    lt = LinkTempo(publish=True, tracked_bpm=lambda: tracked[0]).start()
    try:
        assert wait_until(lambda: lt.peers > 0)

        def peer_bpm():
            return peer.captureAppSessionState().tempo()

        assert wait_until(lambda: abs(peer_bpm() - 93.0) < 0.01)
        tracked[0] = 140.0
        assert wait_until(lambda: abs(peer_bpm() - 140.0) < 0.01)
        lt.tap(110.0)  # a tap sets the session tempo and overrides the tracker
        assert wait_until(lambda: abs(peer_bpm() - 110.0) < 0.01)
    finally:
        lt.close()


def test_a_show_follows_a_link_session_and_falls_back_when_it_ends(peer, tiny_model):
    import subprocess

    from udp_peer import UdpPeer

    osc = UdpPeer()
    args = livedance_cmd(
        "run",
        "--input",
        "demo:house",
        "--model",
        str(tiny_model),
        "--no-window",
        "--duration",
        "20",
        "--osc",
        f"127.0.0.1:{osc.port}",
        "--set",
        "osc.control_port=0",
        "--set",
        'tempo.source="link"',
    )
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_until(
            lambda: osc.messages(0, "/livedance/frame") or proc.poll() is not None, 60
        )
        assert proc.poll() is None, proc.communicate()[1]
        assert wait_until(lambda: peer.numPeers() > 0, 10)  # the show joined the session
        # (Merging picks one of the two timelines; then any peer may set the tempo.) The
        # demo track plays at 124: the tempo the show reports tells whom it follows.
        set_tempo(peer, 100.0)
        time.sleep(4.0)
        linked = osc.messages(time.monotonic() - 3.0, "/livedance/beat")
        peer.enabled = False  # the session ends: the show goes on with its own tracker
        time.sleep(6.0)
        alone = osc.messages(time.monotonic() - 2.5, "/livedance/beat")
        # Seen what we came for: Ctrl-C ends the show (exit 0, as on time) instead of
        # waiting out its 20 s.
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        osc.close()
    assert proc.returncode == 0, stderr
    assert len(linked) >= 3 and all(b[1] == pytest.approx(100.0, abs=0.01) for b in linked)
    assert {b[2] for b in linked} <= {1, 2, 3, 4} and len({b[2] for b in linked}) >= 3
    assert osc.messages(0, "/livedance/bar")
    assert alone and all(abs(b[1] - 100.0) > 5 for b in alone)  # the tracker's 124
    assert "Link" in stderr and "no peers" in stderr
