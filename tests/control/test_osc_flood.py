"""A flood on the control port during a recorded show: 256-message bundles at 200 a second
for 5 s (51,200 messages a second). The rate limit counts messages, not datagrams, and
what is past a sender's allowance is not even decoded, so the show keeps its frames; each
repeated warning is a line every second at most; control records keep the last value per
parameter per tick, so the take grows as a quiet one does. Was: 62,208 'no recorder
configured' lines in 5 s, held frames 1 -> 174, stream.ldr +10.7 MB in 6 s; with the old
per-datagram limit this test measured 28 of 713 frames held and 4,352 log lines."""

import socket
import struct
import subprocess
import time
from pathlib import Path

from helpers import livedance_cmd

from livedance.record.session import open_session
from livedance.record.stream import CONTROL, POSE, StreamReader

# The shipped model, as a show plays it: the tiny test model leaves so much time free that
# even the old per-datagram limit held only 3 frames of 720 under this flood (28 of 713
# with this one).
MODEL = Path(__file__).resolve().parents[2] / "livedance" / "data" / "default.int8.onnx"
# The flood ends ~7 s after the control port is up; 10.5 s keeps 600+ ticks, so that the
# held-frame bound (0.5 % of the ticks) still allows 3 frames, as 12 s did.
DURATION = 10.5
FLOOD_S = 5.0
RATE = 200  # datagrams a second


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _osc_string(s: str) -> bytes:
    b = s.encode() + b"\0"
    return b + b"\0" * (-len(b) % 4)


def bundle(messages: list[bytes]) -> bytes:
    out = b"#bundle\0" + struct.pack(">Q", 1)
    for m in messages:
        out += struct.pack(">i", len(m)) + m
    return out


def energy_bundle(k: int) -> bytes:
    return bundle(
        [
            _osc_string("/livedance/ctl/energy")
            + _osc_string(",f")
            + struct.pack(">f", 0.5 + ((k + i) % 100) / 100)
            for i in range(256)
        ]
    )


def toggle_bundle() -> bytes:
    return bundle([_osc_string("/livedance/ctl/record_toggle") + _osc_string(",")] * 256)


def _show(
    tmp_path,
    name: str,
    flood: list[bytes] | None,
    record: bool = True,
    duration: float = DURATION,
):
    """A show of `duration` s; with `flood`, its datagrams are sent in turn at RATE a
    second for FLOOD_S, starting 2 s after its control port is up. Returns (ticks,
    held, stderr lines, the take or None, datagrams sent)."""
    port = _free_port()
    args = [
        "run",
        "--input",
        "demo:house",
        "--model",
        MODEL,
        "--no-window",
        "-q",
        "--duration",
        duration,
        "--set",
        f"osc.control_port={port}",
    ]
    if record:
        args += ["--record", tmp_path / name]
    show = subprocess.Popen(
        livedance_cmd(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    sent = 0
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:  # until the show has bound its control port
            probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                probe.bind(("127.0.0.1", port))
            except OSError:
                break
            finally:
                probe.close()
            time.sleep(0.05)
        time.sleep(2.0)
        if flood:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 22)
            start = time.monotonic()
            while (now := time.monotonic()) - start < FLOOD_S:
                due = start + sent / RATE
                if due > now:
                    time.sleep(due - now)
                sock.sendto(flood[sent % len(flood)], ("127.0.0.1", port))
                sent += 1
            sock.close()
        out, err = show.communicate(timeout=duration + 90)
    finally:
        if show.poll() is None:
            show.kill()
    assert show.returncode == 0, err[-3000:]
    ticks = int(out.split("stopped after ")[1].split()[0])
    held = int(out.split("held ")[1].split(",")[0])
    take = tmp_path / name / "take-001" if record else None
    return ticks, held, err.splitlines(), take, sent


def test_a_bundle_flood_leaves_the_show_its_frames_the_log_short_and_the_take_small(tmp_path):
    # The quiet show is the baseline of a take's bytes a pose and of the log's start-up
    # lines, which do not grow with its length: 4 s of it tell them as well as 10.5 s.
    q_ticks, q_held, q_err, q_take, _ = _show(tmp_path, "quiet", None, duration=4.0)
    energy = [energy_bundle(k) for k in range(8)]
    assert len(energy[0]) < 65507
    f_ticks, f_held, f_err, f_take, sent = _show(tmp_path, "flood", energy)
    assert sent >= 0.9 * RATE * FLOOD_S  # the flood was sent as meant: ~1000 bundles
    # Held frames: at most 0.5 % of the ticks (the quiet show's own, as measured here).
    assert f_held <= 0.005 * f_ticks, (f_held, f_ticks, q_held)
    # The log: a bounded number of lines (a line a second per kind at most), not one a
    # message.
    extra = len(f_err) - len(q_err)
    assert extra <= 3 * (FLOOD_S + 2), f_err[-20:]
    # The take: per pose, at most 2x the quiet take's size (it is ~1.1x: one energy
    # record a tick).
    q, f = open_session(q_take), open_session(f_take)
    q_size = (q_take / "stream.ldr").stat().st_size / len(q.poses)
    f_size = (f_take / "stream.ldr").stat().st_size / len(f.poses)
    assert f_size <= 2 * q_size, (f_size, q_size)
    energies = [c for c in f.controls if c["name"] == "energy"]
    assert energies  # the flood's controls were applied and recorded...
    # Between two poses (a tick), at most one energy record: read in stream order.
    per_tick, n = [], 0
    for kind, rec in StreamReader(f_take / "stream.ldr"):
        if kind == POSE:
            per_tick.append(n)
            n = 0
        elif kind == CONTROL and rec["name"] == "energy":
            n += 1
    assert max(per_tick) == 1  # ...one value per parameter per tick
    print(
        f"flood: {sent} bundles of 256; held {f_held}/{f_ticks} (quiet {q_held}/{q_ticks}); "
        f"log +{extra} lines; take {f_size:.0f} vs {q_size:.0f} bytes a pose; "
        f"{len(energies)} energy records"
    )


def test_a_flood_of_record_toggles_without_a_recorder_logs_a_line_a_second(tmp_path):
    ticks, held, err, _, sent = _show(tmp_path, "none", [toggle_bundle()], False)
    assert sent >= 0.9 * RATE * FLOOD_S
    lines = [ln for ln in err if "no recorder configured" in ln]
    assert 1 <= len(lines) <= FLOOD_S + 2, lines
    assert held <= 0.005 * ticks, (held, ticks)
    print(f"toggle flood: {len(lines)} 'no recorder' lines, {len(err)} in all; held {held}")
