"""The recorder on its own, fed as the engine feeds it: duration_s is the take's length
(60 poses in 1 s say 1.0, whatever their audio clock says), a flood of one control is
one record a tick, and a start on a full disk (a real, full tmpfs where root may mount
one) is refused with a message and leaves no take behind."""

import json
import os
import subprocess
import time

import numpy as np
import pytest

from livedance.engine.pose import Pose
from livedance.record.recorder import Recorder
from livedance.record.session import open_session
from livedance.record.stream import CONTROL, POSE, StreamReader

POS = np.zeros((24, 3), np.float32)
QUAT = np.tile(np.array([0, 0, 0, 1], np.float32), (24, 1))
TRANS = np.zeros(3, np.float32)


def test_duration_is_the_takes_length_and_controls_are_one_a_tick(tmp_path):
    rec = Recorder(tmp_path / "rec", 48000, 60, record_audio=False)
    take = rec.start()
    assert take is not None
    t0 = time.monotonic()
    for f in range(60):  # 60 poses over 1 s, on an audio clock that reads 3.6 s
        while time.monotonic() < t0 + f / 60:
            time.sleep(0.001)
        rec.pose(Pose(f, POS, QUAT, TRANS, None, False, 2.633 + f / 60, 0.0))
        for k in range(100):
            rec.control("param", "energy", k / 100)
        rec.control("action", "next_seed", None)
        rec.control("action", "next_seed", None)
    rec.close()
    meta = json.loads((take / "session.json").read_text())
    assert meta["complete"] and meta["poses"] == 60
    assert abs(meta["duration_s"] - 59 / 60) < 0.05  # the take's length, not 3.617
    s = open_session(take)
    assert abs(s.duration - meta["duration_s"]) < 0.002
    runs, energy, seeds = [], 0, 0
    for kind, r in StreamReader(take / "stream.ldr"):
        if kind == POSE:
            runs.append((energy, seeds))
            energy = seeds = 0
        elif kind == CONTROL:
            energy += r["name"] == "energy"
            seeds += r["name"] == "next_seed"
    runs.append((energy, seeds))
    assert runs[1:] == [(1, 2)] * 60  # the last energy a tick; every action
    assert [c["value"] for c in s.controls if c["name"] == "energy"] == [0.99] * 60


@pytest.fixture
def full_disk(tmp_path):
    d = tmp_path / "full"
    d.mkdir()
    if (
        os.geteuid() != 0
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(d)], capture_output=True
        ).returncode
    ):
        why = "mounting a tmpfs needs root (and mount(8))"
        if os.environ.get("CI", "").lower() not in ("", "0", "false", "no"):
            pytest.fail(f"{why}: CI runs every test as root", pytrace=False)
        pytest.skip(why)
    (d / "filler").write_bytes(b"\0" * (200 << 10))
    yield d
    subprocess.run(["umount", "-l", str(d)], check=False)


def test_a_start_on_a_full_disk_is_refused_and_leaves_nothing(full_disk, caplog):
    rec = Recorder(full_disk / "rec", 48000, 60)
    assert rec.start() is None and not rec.active
    assert "cannot record to" in rec.error and "free" in rec.error
    assert sorted(p.name for p in full_disk.rglob("*")) == ["filler", "rec"]
    assert rec.takes == []
    for _ in range(50):  # a flood of record_start: refused each time, logged once
        assert rec.start() is None
    assert sum("cannot record" in r.getMessage() for r in caplog.records) == 1
