"""A crew's take: the recorder keeps every dancer (format 2, one CREW record a tick);
`livedance replay` re-sends every dancer byte for byte what went out live (core, td,
packed, and a VMC target's own dancer), to real UDP peers, for a take of a real crew show
(`livedance run --set crew.dancers=3`) and one made here from crew poses;
`export-motion --dancer K` and `--all` write each dancer's BVH, read back by an
independent parser (bvhio); a crew take cut short, or with a broken dancer, reads up to
whole ticks; solo takes stay format 1."""

import json
import subprocess
import time

import numpy as np
import pytest
from crew import SPACING_M, crew_tick
from helpers import livedance_cmd
from udp_peer import UdpPeer

from livedance.errors import InputError
from livedance.motion.skeleton import SMPL_JOINT_NAMES
from livedance.osc.sender import OscOut, parse_target
from livedance.record.recorder import Recorder
from livedance.record.session import open_session
from livedance.record.stream import CREW, POSE, StreamReader

PROFILES = ("core", "td", "packed", "vmc?dancer=2")
TICKS = 90
DANCERS = 3


def record_crew(root, n=DANCERS, ticks=TICKS, targets=()):
    """A take of `ticks` crew ticks at about 60 a second, sent through OscOut to
    `targets` with the recorder as its tap (as the show wires them); the tracking and crew
    events first, a beat now and then."""
    rec = Recorder(root, 48000, 60, dancers=n)
    osc = OscOut([parse_target(t) for t in targets])
    osc.taps.append(rec)
    assert rec.start() is not None
    try:
        osc.send_event("/livedance/tracking", "i", (1,))
        osc.send_event("/livedance/crew", "i", (n,))
        t0 = time.monotonic()
        for f in range(ticks):
            osc.send_pose(crew_tick(n, 1000 + f, phase=(f % 30) / 30))
            if f % 30 == 0:
                osc.send_event("/livedance/beat", "ifi", (f // 30, 120.0, 1 + f // 30 % 4))
            delay = t0 + (f + 1) / 60 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    finally:
        rec.close()
        osc.close()
    return root / "take-001"


@pytest.fixture(scope="module")
def crew_take(tmp_path_factory):
    """A crew take and what its live run sent to each profile's peer."""
    root = tmp_path_factory.mktemp("crew") / "rec"
    peers = [UdpPeer() for _ in PROFILES]
    targets = [f"127.0.0.1:{p.port}/{x}" for p, x in zip(peers, PROFILES, strict=True)]
    take = record_crew(root, targets=targets)
    return take, [p.close(0.5) for p in peers]


def test_a_crew_take_replays_every_dancer_byte_for_byte(crew_take):
    take, live = crew_take
    meta = json.loads((take / "session.json").read_text())
    assert meta["complete"] and meta["format"] == 2 and meta["dancers"] == DANCERS
    assert meta["poses"] == TICKS
    kinds = [k for k, _ in StreamReader(take / "stream.ldr") if k in (POSE, CREW)]
    assert kinds == [CREW] * TICKS  # one record a tick, every dancer in it
    s = open_session(take)
    assert s.dancers == DANCERS and len(s.poses) == TICKS and s.damage is None
    for f in (0, TICKS - 1):
        want = crew_tick(DANCERS, 1000 + f)
        for k in range(DANCERS):
            assert np.array_equal(s.poses[f].dancers[k].positions, want.dancers[k].positions)
            assert np.array_equal(s.poses[f].dancers[k].euler, want.dancers[k].euler.astype("f4"))
    # Live, a tick was 3 bundles a dancer in core, 6 in td, 1 in packed, and 2 to the
    # VMC target (its dancer only); the events went out as messages of their own.
    bundles = [sum(d.startswith(b"#bundle") for d in g) for g in live]
    assert bundles == [TICKS * 3 * DANCERS, TICKS * 6 * DANCERS, TICKS * DANCERS, TICKS * 2]
    assert all(len(g) - b == 2 + TICKS // 30 for g, b in zip(live, bundles, strict=True))
    peers = [UdpPeer() for _ in PROFILES]
    osc = []
    for p, x in zip(peers, PROFILES, strict=True):
        osc += ["--osc", f"127.0.0.1:{p.port}/{x}"]
    proc = subprocess.run(
        livedance_cmd("replay", take, "--no-window", *osc), capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    assert f"replayed {TICKS} of {TICKS} frames" in proc.stdout
    replayed = [p.close(0.5) for p in peers]
    for name, a, b in zip(PROFILES, live, replayed, strict=True):
        assert len(a) > TICKS and a == b, name
    # The VMC target's avatar is dancer 2, where the formation put it (x mirrored).
    from pythonosc.osc_bundle import OscBundle

    roots = [
        m.params
        for d in replayed[3]
        if d.startswith(b"#bundle")
        for m in OscBundle(d)
        if m.address == "/VMC/Ext/Root/Pos"
    ]
    assert len(roots) == TICKS
    assert abs(roots[0][1] - -s.poses[0].dancers[1].positions[0, 0]) < 1e-5


def test_a_crew_shows_take_replays_byte_for_byte(tiny_model, tmp_path):
    """The engine's crew, live: every dancer out on each profile and into the take, and
    back out of it byte for byte; a VMC target for a dancer the show lacks is named."""

    def run(*args):
        peers = [UdpPeer() for _ in PROFILES]
        osc = []
        for p, x in zip(peers, PROFILES, strict=True):
            osc += ["--osc", f"127.0.0.1:{p.port}/{x}"]
        proc = subprocess.run(
            livedance_cmd(*args, *osc), capture_output=True, text=True, timeout=300
        )
        assert proc.returncode == 0, proc.stderr
        return [p.close(0.6) for p in peers], proc

    live, show = run(
        "run",
        "--input",
        "demo:house",
        "--model",
        tiny_model,
        "--no-window",
        "-q",
        "--duration",
        "3",
        "--record",
        tmp_path / "rec",
        "--set",
        "osc.control_port=0",
        "--set",
        "crew.dancers=3",
    )
    take = tmp_path / "rec" / "take-001"
    s = open_session(take)
    meta = json.loads((take / "session.json").read_text())
    assert meta["format"] == 2 and meta["dancers"] == 3 and s.dancers == 3
    ticks = len(s.poses)
    assert ticks > 90 and all(len(p.dancers) == 3 for p in s.poses)
    # Three different dancers, each at its own place on the stage.
    pelvis = np.array([[d.positions[0] for d in p.dancers] for p in s.poses])
    gaps = np.linalg.norm(pelvis[:, :, None] - pelvis[:, None], axis=-1)[:, [0, 0, 1], [1, 2, 2]]
    assert gaps.min() > 0.5
    bundles = [sum(d.startswith(b"#bundle") for d in g) for g in live]
    assert bundles == [ticks * 3 * 3, ticks * 6 * 3, ticks * 3, ticks * 2]
    replayed, rep = run("replay", take, "--no-window")
    assert f"replayed {ticks} of {ticks} frames" in rep.stdout
    for name, a, b in zip(PROFILES, live, replayed, strict=True):
        assert a == b, name
    crew = [d for d in live[0] if d.startswith(b"/livedance/crew\0")]
    assert crew and crew[0].endswith(b"\0\0\0\3")  # ,i 3


def test_export_motion_dancer_k_and_all(crew_take, tmp_path):
    import bvhio

    take, _ = crew_take
    s = open_session(take)

    def export(*args):
        return subprocess.run(
            livedance_cmd("export-motion", take, *args), capture_output=True, text=True
        )

    r = export("--dancer", "2", "--out", tmp_path / "d2.bvh")
    assert r.returncode == 0, r.stderr
    assert "dancer 2 ->" in r.stdout and f"{TICKS} frames" in r.stdout
    root = bvhio.readAsHierarchy(str(tmp_path / "d2.bvh"))
    joints = {j.Name: j for j, _, _ in root.layout()}
    assert bvhio.readAsBvh(str(tmp_path / "d2.bvh")).FrameCount == TICKS
    want = s.positions(2)
    for f in (0, TICKS - 1):
        root.loadPose(f)  # the independent parser's FK: dancer 2's recorded joints
        pos = np.array([list(joints[n].PositionWorld) for n in SMPL_JOINT_NAMES]) / 100.0
        assert np.abs(pos - want[f]).max() < 1e-3
    r = export("--all", "--out", tmp_path / "crew.bvh")
    assert r.returncode == 0, r.stderr
    files = sorted(tmp_path.glob("crew-dancer*.bvh"))
    assert [f.name for f in files] == [f"crew-dancer{k}.bvh" for k in (1, 2, 3)]
    assert (tmp_path / "crew-dancer2.bvh").read_bytes() == (tmp_path / "d2.bvh").read_bytes()
    pelvis = []
    for k, f in enumerate(files, start=1):
        h = bvhio.readAsHierarchy(str(f))
        h.loadPose(0)
        pj = {j.Name: j for j, _, _ in h.layout()}["pelvis"]
        pelvis.append(np.array(list(pj.PositionWorld)) / 100.0)
        assert np.abs(pelvis[-1] - s.positions(k)[0, 0]).max() < 1e-3
    # Each dancer at its place in the line, not all at dancer 1's.
    assert abs((pelvis[2][0] - pelvis[0][0]) - 2 * SPACING_M) < 1.0
    r = export("--dancer", "3", "--out", tmp_path / "d3.csv")
    assert r.returncode == 0, r.stderr
    csv = np.loadtxt(tmp_path / "d3.csv", delimiter=",", skiprows=1)
    assert np.allclose(csv[:, 2:].reshape(TICKS, 24, 3), s.positions(3), atol=1e-5)
    # Bad dancers: the take and what it holds named; bad numbers and both flags: usage.
    r = export("--dancer", "4", "--out", tmp_path / "x.bvh")
    assert r.returncode == 3 and f"--dancer 4: {take} holds 3 dancers (1 to 3)" in r.stderr
    assert not (tmp_path / "x.bvh").exists()
    r = export("--dancer", "0", "--out", tmp_path / "x.bvh")
    assert r.returncode == 2 and "dancers are numbered from 1" in r.stderr
    r = export("--dancer", "two", "--out", tmp_path / "x.bvh")
    assert r.returncode == 2 and "'two' is not a dancer number" in r.stderr
    r = export("--dancer", "2", "--all", "--out", tmp_path / "x.bvh")
    assert r.returncode == 2 and "not allowed with argument" in r.stderr


def test_a_solo_take_stays_format_1_and_dancer_2_of_it_is_refused(tmp_path):
    take = record_crew(tmp_path / "rec", n=1, ticks=12)
    meta = json.loads((take / "session.json").read_text())
    assert meta["format"] == 1 and "dancers" not in meta
    assert {k for k, _ in StreamReader(take / "stream.ldr")} == {POSE, 2}  # poses, events
    s = open_session(take)
    assert s.dancers == 1 and len(s.poses) == 12
    with pytest.raises(InputError, match=r"no dancer 2: the take holds 1 dancer \(a solo"):
        s.motion(2)
    r = subprocess.run(
        livedance_cmd("export-motion", take, "--dancer", "2", "--out", tmp_path / "x.bvh"),
        capture_output=True,
        text=True,
    )
    assert r.returncode == 3 and f"--dancer 2: {take} holds 1 dancer (1 to 1)" in r.stderr


def test_a_crew_take_cut_short_or_broken_reads_whole_ticks(tmp_path, caplog):
    rec = Recorder(tmp_path / "rec", 48000, 60)
    rec.start()
    for f in range(10):
        tick = crew_tick(3, f)
        d2, d3 = tick.dancers[1], tick.dancers[2]
        if f == 4:
            d3.positions = d3.positions * np.nan  # a broken dancer: the tick is left out
        if f == 6:
            d2.quats = np.zeros_like(d2.quats)  # no rotation: dancer 2's last good one held
        rec.pose(tick)
    time.sleep(0.4)
    rec.close()
    take = tmp_path / "rec" / "take-001"
    s = open_session(take)
    assert len(s.poses) == 9 and s.skipped == {"non-finite poses": 1} and s.repaired == [6]
    five = next(p for p in s.poses if p.frame == 5)
    six = next(p for p in s.poses if p.frame == 6)
    assert np.array_equal(six.dancers[1].quats, five.dancers[1].quats)  # dancer 2: held
    assert np.array_equal(six.dancers[0].quats, crew_tick(3, 6).quats)  # dancer 1: its own
    data = (take / "stream.ldr").read_bytes()
    (take / "stream.ldr").write_bytes(data[:-100])  # a crash inside the last tick's record
    s = open_session(take)
    assert "cut short" in s.describe_damage() and len(s.poses) == 8
    assert {len(p.dancers) for p in s.poses} == {3}
    # A newer format is refused by name; a CREW record of 9 dancers is damage there.
    meta = json.loads((take / "session.json").read_text())
    (take / "session.json").write_text(json.dumps(dict(meta, format=3)))
    with pytest.raises(InputError, match=r"format 3 is newer than this livedance reads \(2\)"):
        open_session(take)
    (take / "session.json").write_text(json.dumps(meta))
    from livedance.record.stream import CREW_COUNT, POSE_HEAD, _frame

    bad = _frame(CREW, POSE_HEAD.pack(11, 0.2, 0.2, 0.0) + CREW_COUNT.pack(9) + b"\0" * 4)
    (take / "stream.ldr").write_bytes(data + bad)
    s = open_session(take)
    assert "crew record of 9 dancers (a crew has 2 to 8)" in s.describe_damage()
    assert len(s.poses) == 9


def test_the_recorder_estimates_a_crews_rate():
    solo = Recorder("/nonexistent", 48000, 60, record_audio=False)
    crew = Recorder("/nonexistent", 48000, 60, record_audio=False, dancers=8)
    per_pose = 4 * 243
    assert crew.bytes_per_second() - solo.bytes_per_second() == 60 * (7 * per_pose + 4)


def test_a_vmc_target_for_a_dancer_the_show_lacks_is_refused_at_start():
    from livedance.config import Config, apply_overrides
    from livedance.errors import ConfigError
    from livedance.show.harness import open_engine

    cfg = apply_overrides(Config(), ["crew.dancers=2"])
    with pytest.raises(ConfigError, match=r"dancer 3, but the show has 2 dancers"):
        open_engine(cfg, "demo", None, ["127.0.0.1:39539/vmc?dancer=3"], realtime=False)
