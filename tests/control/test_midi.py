"""MIDI through real JACK MIDI ports on the JACK dummy server (mido's rtmidi UNIX_JACK
backend): CCs and notes change the show as seen in its OSC output, MIDI clock at a known
tempo sets the BPM, a lost port is reopened by name, `midi learn` binds and saves, and
bad ports and mapping files give clear errors."""

import os
import subprocess
import time

import mido
import numpy as np
import pytest
from helpers import livedance_cmd, wait_until
from udp_peer import UdpPeer

from livedance.control.mapping import load_mapping
from livedance.control.tempo import CLOCK_TIMEOUT_S
from livedance.errors import ConfigError


def jack_backend():
    return mido.Backend("mido.backends.rtmidi/UNIX_JACK")


def connected(port: str) -> bool:
    """Whether something (the show's MIDI input) is connected to our JACK MIDI port."""
    out = subprocess.run(["jack_lsp", "-c"], capture_output=True, text=True, timeout=5).stdout
    lines = out.splitlines()
    for i, line in enumerate(lines):
        if not line.startswith(" ") and line.endswith(port):
            return i + 1 < len(lines) and lines[i + 1].startswith(" ")
    return False


def turns_to(osc, since: float, rest: bool, timeout: float = 20.0) -> bool:
    """Whether the left knee's rotations sent after `since` come to be all at rest (or
    not at rest): the show has applied a control sent at `since`."""

    def check() -> bool:
        q = np.array(quats(osc, since)[-20:])
        return len(q) == 20 and np.allclose(q, [0, 0, 0, 1], atol=1e-4) == rest

    return wait_until(check, timeout)


@pytest.fixture(scope="module")
def show(jack_server, tiny_model, tmp_path_factory):
    """A running show with MIDI in from a virtual JACK MIDI port the tests own: one show
    for the module's three tests (a start-up each was most of their time). Each leaves it
    as it found it: moving, its port open (test_lost_port_is_reopened_by_name reopens it)."""
    b = jack_backend()
    port_name = f"ldtest{os.getpid()}"
    out = b.open_output(port_name, virtual=True)
    osc = UdpPeer()
    args = livedance_cmd(
        "run",
        "--input",
        "demo:house",
        "--model",
        str(tiny_model),
        "--no-window",
        "-q",
        "--duration",
        "90",
        "--osc",
        f"127.0.0.1:{osc.port}",
        "--set",
        "osc.control_port=0",
        "--set",
        f'midi.input="{port_name}"',
        "--set",
        'midi.api="UNIX_JACK"',
        "--set",
        "midi.clock=true",
    )
    # stderr to a file: a failing test shows what the show said so far
    log = tmp_path_factory.mktemp("midi_show") / "stderr.txt"
    err_file = open(log, "w")
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=err_file, text=True)
    state = {"out": out, "osc": osc, "proc": proc, "name": port_name, "backend": b}
    state["said"] = lambda: log.read_text()[-3000:]
    try:
        assert wait_until(
            lambda: osc.messages(0, "/livedance/frame") or proc.poll() is not None, 60
        )
        assert proc.poll() is None, proc.communicate()[1]
        assert wait_until(lambda: connected(port_name), 20)  # the show's MIDI in is there
        yield state
    finally:
        proc.terminate()
        try:
            proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
        err_file.close()
        state["stderr"] = log.read_text()
        osc.close()
        state["out"].close()


def quats(osc, t0, joint="left_knee"):
    return osc.messages(t0, f"/livedance/p1/{joint}/rot")


def test_cc_sets_energy_and_note_freezes_seen_in_osc(show):
    out, osc = show["out"], show["osc"]
    t0 = time.monotonic()
    out.send(mido.Message("control_change", control=1, value=0))  # energy -> 0
    assert turns_to(osc, t0, rest=True)  # energy 0: every joint at rest
    t1 = time.monotonic()
    out.send(mido.Message("control_change", control=1, value=127))  # energy -> 2
    assert turns_to(osc, t1, rest=False)
    t2 = time.monotonic()
    out.send(mido.Message("note_on", note=37, velocity=100))  # freeze_toggle

    def held(since: float, still: bool = True) -> bool:  # the last 30 poses (not) identical
        pos = osc.messages(since, "/livedance/p1/pelvis/pos")[-30:]
        return len(pos) == 30 and (np.ptp(np.array(pos), axis=0).max() < 1e-6) == still

    assert wait_until(lambda: held(t2), 20)  # the pose holds
    t3 = time.monotonic()
    out.send(mido.Message("note_on", note=37, velocity=100))  # toggled back: it moves again
    assert wait_until(lambda: held(t3, still=False), 20)


def test_midi_clock_sets_the_bpm(show):
    """A 100 BPM MIDI clock overrides the demo track's own tempo (124). Under load the
    test's own sender can stall: where it fell more than CLOCK_TIMEOUT_S behind, the
    show rightly lapsed to the audio tempo for a while, and only the beats are judged
    that came while the clock was kept up (the sender's own lateness, measured)."""
    out, osc = show["out"], show["osc"]
    bpm = 100.0
    period = 60.0 / (bpm * 24)
    out.send(mido.Message("start"))
    t0 = time.monotonic()
    k = 0
    stalls: list[tuple[float, float]] = []  # (from, to): the sender was late past the timeout
    while time.monotonic() - t0 < 8.0:
        k += 1
        due = t0 + k * period
        now = time.monotonic()
        if now - due > CLOCK_TIMEOUT_S:
            stalls.append((due, now))
        out.send(mido.Message("clock"))
        delay = t0 + (k + 1) * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    out.send(mido.Message("stop"))
    beats = [
        b
        for b in osc.messages_with_time(t0 + 2.0, "/livedance/beat")
        if not any(a - 0.1 <= b[0] <= z + 2 * CLOCK_TIMEOUT_S for a, z in stalls)
    ]
    said = f"stalls {stalls}; the show said:\n{show['said']()}"
    assert len(beats) >= 5, (len(beats), said)
    tempos = np.array([b[1][1] for b in beats])
    # Tempo is read from the driver's timestamps (JACK's audio clock, which is what the
    # music is clocked by too). The dummy driver's clock runs up to a few per cent off wall
    # time on a stalling VM, while the test paces its clock by wall time: allow 4 %. The
    # demo track's own tempo (124) is far outside that.
    assert np.median(tempos) == pytest.approx(bpm, rel=0.04), (tempos.round(1), said)


def test_lost_port_is_reopened_by_name(show):
    b, osc = show["backend"], show["osc"]
    show["out"].close()  # the controller is unplugged
    t0 = time.monotonic()
    assert wait_until(lambda: len(quats(osc, t0)) > 60, 20)  # a second of poses later
    assert show["proc"].poll() is None  # the show goes on
    show["out"] = b.open_output(show["name"], virtual=True)  # plugged back in
    assert wait_until(lambda: connected(show["name"]), 20)  # reopened by name
    t1 = time.monotonic()
    show["out"].send(mido.Message("control_change", control=1, value=0))
    assert turns_to(osc, t1, rest=True)


def test_midi_learn_binds_and_saves(jack_server, tmp_path):
    b = jack_backend()
    name = f"ldlearn{os.getpid()}"
    out = b.open_output(name, virtual=True)
    try:
        mapping = tmp_path / "m.toml"
        proc = subprocess.Popen(
            livedance_cmd(
                "midi",
                "learn",
                "dimmer",
                "--port",
                name,
                "--mapping",
                str(mapping),
                "--timeout",
                "30",
                "--set",
                'midi.api="UNIX_JACK"',
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = proc.stdout.readline()
        assert "listening on" in line, proc.stderr.read() if proc.poll() else line
        time.sleep(0.5)
        out.send(mido.Message("control_change", channel=2, control=21, value=40))
        stdout, stderr = proc.communicate(timeout=30)
        assert proc.returncode == 0, stderr
        assert "bound CC 21 (channel 2) -> dimmer" in stdout
        m = load_mapping(mapping)
        b21 = m.find_cc(2, 21)
        assert b21 is not None and b21.param == "dimmer" and m.find_cc(0, 21) is None
        assert any(c.param == "energy" for c in m.cc)  # the rest of the mapping kept
    finally:
        out.close()


def test_unknown_port_lists_ports_and_devices_lists_midi(jack_server, tiny_model):
    b = jack_backend()
    name = f"ldlist{os.getpid()}"
    out = b.open_output(name, virtual=True)
    try:
        r = subprocess.run(
            livedance_cmd("devices", "--set", 'midi.api="UNIX_JACK"'),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 0 and "MIDI inputs:" in r.stdout and name in r.stdout
        r = subprocess.run(
            livedance_cmd(
                "run",
                "--input",
                "demo",
                "--model",
                str(tiny_model),
                "--no-window",
                "--duration",
                "1",
                "--set",
                'midi.input="NoSuchController"',
                "--set",
                'midi.api="UNIX_JACK"',
                "--set",
                "osc.control_port=0",
            ),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 3
        assert "MIDI input 'NoSuchController': no port name contains it; ports:" in r.stderr
        assert name in r.stderr
    finally:
        out.close()


@pytest.mark.parametrize(
    "text,line,match",
    [
        (
            "[[cc]]\ncc = 1\nparam = 'energy'\n\n[[cc]]\ncc = 2\nparam = 'enrgy'\n",
            7,
            "param 'enrgy' is not a continuous parameter",
        ),
        ("[[note]]\nnote = 200\naction = 'reseed'\n", 2, "note must be an integer 0-127"),
        ("[[note]]\nnote = 36\naction = 'explode'\n", 3, "action 'explode' is unknown"),
        ("[[cc]]\ncc = 3\nparam = 'dimmer'\nmax = 5.0\n", 4, "max 5.0 is outside dimmer"),
        ("[[cc]]\ncc = 3\nparam = 'dimmer'\ncolour = 1\n", 4, "unknown key 'colour'"),
    ],
)
def test_malformed_mapping_names_file_and_line(tmp_path, text, line, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=rf"bad.toml:{line}: .*{match}"):
        load_mapping(f)
    f.write_text("[[cc]\ncc = 1\n")
    with pytest.raises(ConfigError, match=r"bad.toml: not valid TOML: .*line 1"):
        load_mapping(f)


def test_shipped_mapping_loads():
    m = load_mapping()
    assert m.find_cc(0, 1).param == "energy" and m.find_note(5, 42).action == "tap_tempo"
