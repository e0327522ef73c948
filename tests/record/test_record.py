"""Rehearsal recording through the `livedance` script with real UDP peers: a take replays
byte for byte the OSC the live run sent; a SIGKILL mid-take loses under a second and the
take still replays and exports; a damaged take replays up to the damage and says where;
the disk filling up (a real tmpfs) stops the recording, not the show; recording started
and stopped by OSC actions; export to BVH read by bvhio, npz and CSV."""

import json
import os
import resource
import signal
import socket
import struct
import subprocess
import time

import numpy as np
import pytest
import soundfile as sf
from helpers import livedance_cmd
from udp_peer import UdpPeer
from x_screen import dancer_on_screen

from livedance.engine.pose import Pose
from livedance.record.session import open_session


def frame_seconds(datagrams: list[bytes]) -> list[float]:
    """Seconds of every /livedance/frame message (first message of each core bundle)."""
    out = []
    tag = b"/livedance/frame\x00\x00\x00\x00,iff\x00\x00\x00\x00"
    for d in datagrams:
        k = d.find(tag)
        if k >= 0:
            out.append(struct.unpack(">f", d[k + len(tag) + 4 : k + len(tag) + 8])[0])
    return out


def core_messages(datagrams: list[bytes]) -> list[tuple[str, list]]:
    from pythonosc.osc_bundle import OscBundle
    from pythonosc.osc_message import OscMessage

    out = []
    for d in datagrams:
        msgs = list(OscBundle(d)) if OscBundle.dgram_is_bundle(d) else [OscMessage(d)]
        out += [(m.address, list(m.params)) for m in msgs]
    return out


def livedance(*args, **kw):
    return subprocess.Popen(
        livedance_cmd(*map(str, args)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def show_args(model, *extra):
    return [
        "run",
        "--input",
        "demo:house",
        "--model",
        model,
        "--no-window",
        "-q",
        "--set",
        "osc.control_port=0",
        *extra,
    ]


def replay_to(take, *targets_profiles):
    catchers = [UdpPeer() for _ in targets_profiles]
    osc = []
    for c, prof in zip(catchers, targets_profiles, strict=True):
        osc += ["--osc", f"127.0.0.1:{c.port}/{prof}"]
    proc = livedance("replay", take, "--no-window", *osc)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    return [c.close(0.6) for c in catchers], out, err


def test_replay_is_byte_for_byte_the_live_osc(tiny_model, tmp_path):
    core, td, vmc = UdpPeer(), UdpPeer(), UdpPeer()
    proc = livedance(
        *show_args(
            tiny_model,
            "--duration",
            "3",
            "--record",
            tmp_path / "rec",
            "--osc",
            f"127.0.0.1:{core.port}/core",
            "--osc",
            f"127.0.0.1:{td.port}/td",
            "--osc",
            f"127.0.0.1:{vmc.port}/vmc",
        )
    )
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    live_core, live_td, live_vmc = core.close(0.6), td.close(0.6), vmc.close(0.6)
    take = tmp_path / "rec" / "take-001"
    assert f"recorded {take}" in out
    meta = json.loads((take / "session.json").read_text())
    assert meta["complete"] and meta["fps"] == 60 and (take / meta["model"]["file"]).is_file()
    (rep_core, rep_td, rep_vmc), rout, _ = replay_to(tmp_path / "rec", "core", "td", "vmc")
    assert len(live_core) > 400 and len(live_td) > 400
    assert rep_core == live_core
    assert rep_td == live_td
    # VMC's tracking flag too: the take records when the show held (the first frames,
    # before the first forecast) and replays it.
    assert rep_vmc == live_vmc
    tracking = [m for m in core_messages(live_core) if m[0] == "/livedance/tracking"]
    assert tracking and tracking[0][1] in ([0], [1])
    s = open_session(take)
    assert s.damage is None and len(s.poses) > 90 and len(s.features) > 90
    audio, sr = sf.read(take / "audio.wav", dtype="float32")
    assert sr == 48000 and abs(len(audio) / sr - len(s.features) / 60) < 0.05
    assert np.abs(audio).max() > 0.05  # the demo music, not silence


def test_sigkill_loses_under_a_second_and_the_take_still_replays(tiny_model, tmp_path):
    core = UdpPeer()
    proc = livedance(
        *show_args(
            tiny_model,
            "--duration",
            "60",
            "--record",
            tmp_path / "r",
            "--osc",
            f"127.0.0.1:{core.port}",
        )
    )
    try:
        deadline = time.monotonic() + 60
        while len(frame_seconds(core.data)) < 60 * 4 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert proc.poll() is None
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    live = core.close(0.6)
    live_last = frame_seconds(live)[-1]
    take = tmp_path / "r" / "take-001"
    s = open_session(take)
    assert not s.meta["complete"]
    assert live_last - s.poses[-1].seconds < 1.0, (live_last, s.poses[-1].seconds)
    (rep,), _, err = replay_to(take, "core")
    # The replay is the live stream up to where the take ends.
    assert len(rep) > 0 and rep == live[: len(rep)]
    assert len(live) - len(rep) < 60 * 6  # < 1 s of datagrams (3 bundles + events/frame)
    audio, sr = sf.read(take / "audio.wav", dtype="float32")
    assert abs(len(audio) / sr - s.poses[-1].seconds) < 1.0
    out = subprocess.run(
        livedance_cmd("export-motion", take, "--out", tmp_path / "k.bvh"),
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr


def test_damaged_take_replays_up_to_the_damage_and_says_where(tiny_model, tmp_path):
    proc = livedance(*show_args(tiny_model, "--duration", "2", "--record", tmp_path / "d"))
    assert proc.wait(120) == 0
    take = tmp_path / "d" / "take-001"
    full = open_session(take)
    data = bytearray((take / "stream.ldr").read_bytes())
    cut = len(data) // 2
    data[cut] ^= 0xFF  # flip a byte in the middle
    (take / "stream.ldr").write_bytes(bytes(data))
    s = open_session(take)
    assert s.damage is not None and 0 < len(s.poses) < len(full.poses)
    assert s.damage.offset <= cut
    (rep,), out, err = replay_to(take, "core")
    assert "checksum mismatch at byte" in err and f"{len(s.poses)} of {len(s.poses)}" in out
    # Cut short inside a record: the same, "cut short".
    (take / "stream.ldr").write_bytes(bytes(data[: cut - 7]))
    (_,), out, err = replay_to(take, "core")
    assert "cut short" in err or "checksum" in err


def _small_disk(path):
    """A real filesystem that fills up: a 1 MiB tmpfs (root), else a 1 MiB file-size limit
    (RLIMIT_FSIZE; writes then fail with EFBIG, the same error path)."""
    path.mkdir()
    if (
        os.geteuid() == 0
        and subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(path)], capture_output=True
        ).returncode
        == 0
    ):
        return None, lambda: subprocess.run(["umount", "-l", str(path)], check=False)

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, 1 << 20))

    return limit, lambda: None


def test_disk_full_stops_the_recording_not_the_show(tiny_model, tmp_path):
    disk = tmp_path / "disk"
    preexec, cleanup = _small_disk(disk)
    try:
        proc = livedance(
            *show_args(tiny_model, "--duration", "8", "--record", disk / "rec"), preexec_fn=preexec
        )
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        assert "recording stopped" in err and ("No space left" in err or "too large" in err)
        ticks = int(out.split("stopped after ")[1].split()[0])
        dropped = int(out.split("dropped ")[1].split(",")[0])
        assert ticks + dropped > 8 * 60 * 0.9  # the show ran its full length
        s = open_session(disk / "rec")
        assert 0 < s.duration < 7.5  # what fitted is kept and opens
    finally:
        cleanup()


@pytest.mark.requires("liblo")
def test_recording_started_and_stopped_by_osc_actions(tiny_model, tmp_path):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    proc = livedance(
        "run",
        "--input",
        "demo",
        "--model",
        tiny_model,
        "--no-window",
        "-q",
        "--duration",
        "6",
        "--record",
        tmp_path / "a",
        "--set",
        "record.autostart=false",
        "--set",
        f"osc.control_port={port}",
    )
    try:
        time.sleep(2.5)
        subprocess.run(
            ["oscsend", "localhost", str(port), "/livedance/ctl/record_start"], check=True
        )
        time.sleep(1.5)
        subprocess.run(
            ["oscsend", "localhost", str(port), "/livedance/ctl/energy", "f", "1.5"], check=True
        )
        time.sleep(0.5)
        subprocess.run(
            ["oscsend", "localhost", str(port), "/livedance/ctl/record_stop"], check=True
        )
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    s = open_session(tmp_path / "a" / "take-001")
    assert s.meta["complete"] and 1.0 < s.duration < 3.5
    assert {"kind": "param", "name": "energy", "value": 1.5}.items() <= next(
        c for c in s.controls if c["name"] == "energy"
    ).items()


def names_order():
    from livedance.motion.skeleton import SMPL_JOINT_NAMES

    return SMPL_JOINT_NAMES


def test_export_motion_formats(tiny_model, tmp_path):
    import bvhio

    proc = livedance(*show_args(tiny_model, "--duration", "2", "--record", tmp_path / "e"))
    assert proc.wait(120) == 0
    s = open_session(tmp_path / "e")
    n = len(s.poses)
    for ext in ("bvh", "npz", "csv"):
        r = subprocess.run(
            livedance_cmd(
                "export-motion",
                tmp_path / "e",
                "--out",
                tmp_path / f"m.{ext}",
            ),
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0, r.stderr
    root = bvhio.readAsHierarchy(str(tmp_path / "m.bvh"))
    names = [j.Name for j, _, _ in root.layout()]
    assert len(names) == 24 and names[0] == "pelvis" and "right_hand" in names
    assert bvhio.readAsBvh(str(tmp_path / "m.bvh")).FrameCount == n
    joints = {j.Name: j for j, _, _ in root.layout()}
    root.loadPose(n - 1)  # the independent parser's FK agrees with the recorded positions
    pos = np.array([list(joints[nm].PositionWorld) for nm in names_order()]) / 100.0
    assert np.abs(pos - s.positions()[-1]).max() < 1e-3
    z = np.load(tmp_path / "m.npz")
    assert z["smpl_poses"].shape == (n, 72) and z["smpl_trans"].shape == (n, 3)
    csv = np.loadtxt(tmp_path / "m.csv", delimiter=",", skiprows=1)
    assert csv.shape == (n, 2 + 72)
    assert np.allclose(csv[:, 2:].reshape(n, 24, 3), s.positions(), atol=1e-5)
    # The BVH's FK matches the recorded joint positions.
    from livedance.motion.files import load_motion

    back = load_motion(tmp_path / "m.bvh").joints()
    assert np.abs(back - s.positions()).max() < 1e-3
    bad = subprocess.run(
        livedance_cmd(
            "export-motion",
            tmp_path / "e",
            "--out",
            tmp_path / "m.fbx",
        ),
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 3 and "expected one of .bvh, .npz, .csv" in bad.stderr


def test_replay_draws_in_the_window(tiny_model, tmp_path, x_display):
    proc = livedance(*show_args(tiny_model, "--duration", "3", "--record", tmp_path / "w"))
    assert proc.wait(120) == 0
    env = dict(os.environ, DISPLAY=x_display, XDG_CONFIG_HOME=str(tmp_path))
    rep = livedance("replay", tmp_path / "w", "--loop", "--osc", "127.0.0.1:9481", env=env)
    try:
        seen = dancer_on_screen(x_display, rep, every=0.3) is not None
        rep.send_signal(signal.SIGTERM)
        out, err = rep.communicate(timeout=30)
    finally:
        if rep.poll() is None:
            rep.kill()
    assert seen, "the replay drew nothing"
    assert rep.returncode == 0, err
    assert "replayed" in out


def test_replay_from_to_sends_that_stretch_at_its_timing(tiny_model, tmp_path):
    proc = livedance(*show_args(tiny_model, "--duration", "3", "--record", tmp_path / "ft"))
    assert proc.wait(120) == 0
    s = open_session(tmp_path / "ft")
    peer = UdpPeer()
    t0 = time.monotonic()
    rep = livedance(
        "replay",
        tmp_path / "ft",
        "--no-window",
        "--from",
        "1",
        "--to",
        "2",
        "--osc",
        f"127.0.0.1:{peer.port}",
    )
    out, err = rep.communicate(timeout=60)
    assert rep.returncode == 0, err
    peer.close(0.5)
    n = int(out.split("replayed ")[1].split()[0])
    w0 = s.poses[0].wall
    expect = sum(1 <= p.wall - w0 <= 2 for p in s.poses)
    assert n == expect and 30 <= n <= 70  # a second of ticks (fewer if the VM stalled)
    frames = peer.messages(address="/livedance/frame")
    assert len(frames) == 3 * n  # three core bundles per frame
    span = peer.times[-1] - peer.times[0]
    assert 0.8 < span < 3.0  # sent over about the second it covers, not in a burst
    assert time.monotonic() - t0 < 30


def test_unwritable_record_folder_is_a_clear_error_before_the_show(tiny_model, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    proc = livedance(*show_args(tiny_model, "--duration", "2", "--record", blocker / "rec"))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 3
    assert "--record: cannot record to" in err and "Traceback" not in err


def test_a_flurry_of_record_toggles_makes_one_take_and_the_model_is_stored_once(
    tiny_model, tmp_path
):
    from livedance.record.recorder import Recorder

    rec = Recorder(tmp_path / "rec", 48000, 60, model_path=tiny_model)
    hop = np.zeros(800, np.float32)
    feats = np.zeros(35, np.float32)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.6:  # 30 toggles in well under a second
        rec.start() if not rec.active else rec.stop()
        rec.audio(hop, 0, feats)
        time.sleep(0.02)
    rec.stop()
    time.sleep(MIN_TAKE_WAIT)  # the deferred stop ends the take at one second
    assert not rec.active
    rec.start()  # a later start is a new take
    rec.audio(hop, 1, feats)
    time.sleep(1.1)
    rec.close()
    takes = sorted((tmp_path / "rec").glob("take-*"))
    assert [t.name for t in takes] == ["take-001", "take-002"]
    models = list((tmp_path / "rec" / "models").glob("*.onnx"))
    assert len(models) == 1  # stored once, content-addressed
    for t in takes:
        meta = json.loads((t / "session.json").read_text())
        assert meta["complete"] and (t / meta["model"]["file"]).resolve() == models[0].resolve()
        assert meta["duration_s"] >= 0 and not (t / "model.onnx").exists()


MIN_TAKE_WAIT = 1.2


def test_a_take_with_nan_poses_and_malformed_events_replays_what_is_sound(tmp_path):
    import threading

    from livedance.record.recorder import Recorder
    from livedance.record.replay import replay

    rec = Recorder(tmp_path / "rec", 48000, 60)
    rec.start()
    pos = np.zeros((24, 3), np.float32)
    quat = np.tile(np.array([0, 0, 0, 1], np.float32), (24, 1))
    for f in range(8):
        p = pos + f * 0.01
        if f in (3, 5):
            p = p * np.nan
        rec.pose(Pose(f, p, quat, np.zeros(3, np.float32), None, False, f / 60, 0.0))
        rec.event("/livedance/beat", "if", (f, 120.0))
        rec.event("/livedance/beat", "if", ("x", 120.0))  # wrong type
        rec.event("/livedance/onset", "ff", (1.0,))  # too few values
        time.sleep(0.05)
    time.sleep(1.0)
    rec.close()
    s = open_session(tmp_path / "rec" / "take-001")
    assert len(s.poses) == 6 and s.skipped == {"non-finite poses": 2, "malformed events": 16}
    assert all(np.isfinite(p.positions).all() for p in s.poses)
    out = tmp_path / "take.bvh"
    proc = livedance("export-motion", tmp_path / "rec" / "take-001", "--out", out)
    assert proc.wait(60) == 0
    assert "nan" not in out.read_text().lower()

    class Counter:
        sent = 0

        def send_pose(self, *a):
            self.sent += 1

        def send_event(self, *a):
            pass

    one = open_session(tmp_path / "rec" / "take-001")
    one.poses, one.events = one.poses[:1], one.events[:1]
    stop = threading.Event()
    threading.Timer(1.0, stop.set).start()
    c = Counter()
    replay(one, c, loop=True, stop=stop)
    assert c.sent <= 2 * 60  # paced at the take's frame rate, not a busy loop


def test_a_session_json_with_wrong_types_is_named_and_the_take_still_reads(tmp_path):
    """session.json fields of the wrong type: a format that is not a number is refused
    with the file named; a bad fps or complete flag is named and its default used; control
    records without a time, kind or name are skipped and counted."""
    from livedance.errors import InputError
    from livedance.record.recorder import Recorder

    rec = Recorder(tmp_path / "rec", 48000, 60)
    rec.start()
    quat = np.tile(np.array([0, 0, 0, 1], np.float32), (24, 1))
    for f in range(4):
        rec.pose(
            Pose(
                f,
                np.zeros((24, 3), np.float32),
                quat,
                np.zeros(3, np.float32),
                None,
                False,
                f / 60,
                0.0,
            )
        )
        rec.control("osc", "energy", 1.5)
        rec.control("osc", 7, 1.5)  # a name that is not a string
        time.sleep(0.05)
    time.sleep(1.0)
    rec.close()
    take = tmp_path / "rec" / "take-001"
    meta_path = take / "session.json"
    meta = json.loads(meta_path.read_text())
    s = open_session(take)
    assert len(s.controls) == 4 and s.skipped == {"malformed control records": 4}
    for bad, check in (
        ({"fps": "sixty"}, lambda s: s.fps == 60.0),
        ({"fps": -5}, lambda s: s.fps == 60.0),
        ({"complete": "yes"}, lambda s: s.meta["complete"] is False),
    ):
        meta_path.write_text(json.dumps(dict(meta, **bad)))
        s = open_session(take)
        assert check(s) and len(s.poses) == 4
    meta_path.write_text(json.dumps(dict(meta, format="abc")))
    with pytest.raises(InputError, match="session.json: format 'abc' is not a format"):
        open_session(take)
    meta_path.write_text("[1, 2]")
    assert open_session(take).fps == 60.0
    proc = livedance("export-motion", take, "--out", tmp_path / "t.csv")
    assert proc.wait(60) == 0
