"""Recording onto a small disk: a real 2 MB and 5 MB tmpfs (root), else a fake one, a
per-file size limit (RLIMIT_FSIZE: writes fail with EFBIG, the same error path; the
free-space check at the start cannot see it), said so in the test's output.

The shipped 4.5 MB model does not fit beside a take there: it is named by its SHA-256
and not copied, the poses come first and fill the disk, the files are cut back to their
last whole record, session.json is closed, nothing partial is left, and the messages say
what is true (the poses and seconds they name are those the take holds). A record_start
on the full disk then is refused with a message and leaves no take behind. Was: the model
copy filled the disk first (0-byte stream.ldr, a 3.1 MB .onnx.partial), a traceback on
record_start, empty take-002/ with a 0-byte session.json.tmp."""

import json
import os
import re
import resource
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
import soundfile as sf
from helpers import livedance_cmd

from livedance.record.session import open_session

MODEL = Path(__file__).resolve().parents[2] / "livedance" / "data" / "default.int8.onnx"


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _disk(path: Path, size_mb: int):
    """(preexec_fn, cleanup, real): a tmpfs of `size_mb`, else the per-file fake."""
    path.mkdir()
    if (
        os.geteuid() == 0
        and subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size_mb}m", "tmpfs", str(path)],
            capture_output=True,
        ).returncode
        == 0
    ):
        return None, lambda: subprocess.run(["umount", "-l", str(path)], check=False), True
    print(f"no tmpfs here (not root): faking a {size_mb} MB disk with a file-size limit")
    limit = size_mb << 20

    def preexec():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return preexec, lambda: None, False


# 2 MB: the model (4.3 MiB) cannot fit; 5 MB: it would, leaving less than its room for the
# take. Each show runs the time the disk takes to fill (about 270 kB a second: 7.8 and
# 19.4 s) and ~4 s more, for the record_start on the full disk.
@pytest.mark.parametrize(("size_mb", "duration"), [(2, 12.0), (5, 23.0)])
def test_a_small_disk_keeps_the_poses_leaves_nothing_partial_and_says_what_is_true(
    tmp_path, size_mb, duration
):
    disk = tmp_path / "disk"
    preexec, cleanup, real = _disk(disk, size_mb)
    port = _free_port()
    try:
        show = subprocess.Popen(
            livedance_cmd(
                "run",
                "--input",
                "demo:house",
                "--model",
                MODEL,
                "--no-window",
                "-q",
                "--duration",
                duration,
                "--record",
                disk / "rec",
                "--set",
                f"osc.control_port={port}",
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=preexec,
        )
        try:
            t0 = time.monotonic()
            # Once the take has stopped (the disk is full), ask for a new one by OSC.
            while time.monotonic() - t0 < duration + 60 and show.poll() is None:
                meta = disk / "rec" / "take-001" / "session.json"
                if meta.is_file() and json.loads(meta.read_text()).get("complete"):
                    break
                time.sleep(0.2)
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.sendto(b"/livedance/ctl/record_start\0,\0\0\0", ("127.0.0.1", port))
            sock.close()
            out, err = show.communicate(timeout=duration + 90)
        finally:
            if show.poll() is None:
                show.kill()
        assert show.returncode == 0, err[-3000:]
        assert "Traceback" not in err, err[-3000:]
        rec = disk / "rec"
        files = sorted(p.relative_to(rec).as_posix() for p in rec.rglob("*") if p.is_file())
        print(f"{size_mb} MB {'tmpfs' if real else 'fake disk'}: {files}")
        # Nothing partial: no .partial, no .tmp, no second take, no model copy.
        assert files == [
            "take-001/audio.wav",
            "take-001/config.toml",
            "take-001/session.json",
            "take-001/stream.ldr",
        ], files
        take = rec / "take-001"
        m = re.search(
            r"recording stopped: .*?; the take up to here \(([\d.]+) s, (\d+) poses\)"
            r" is kept in (\S+), the show goes on",
            err,
        )
        assert m, err[-3000:]
        said_s, said_poses = float(m.group(1)), int(m.group(2))
        assert m.group(3) == str(take)
        s = open_session(take)
        assert s.damage is None  # cut back to whole records
        assert len(s.poses) == said_poses and s.meta["poses"] == said_poses  # true
        assert abs(s.meta["duration_s"] - said_s) < 0.06
        assert abs(s.duration - said_s) < 0.1  # the take's length, by its poses' wall times
        assert s.meta["complete"] and "No space left" in s.meta["stopped"] or not real
        # The poses come first: the disk held them, not the model (named by hash).
        model = s.meta["model"]
        assert model["file"] is None and len(model["sha256"]) == 64
        rate = 1300 * 60 + 4 * 48000  # bytes a second of stream and audio
        assert said_s > 0.7 * (size_mb << 20) / rate, said_s
        audio = sf.info(take / "audio.wav")
        assert abs(audio.duration - said_s) < 0.5  # the audio header says what is there
        # record_start on the full disk: refused, said, nothing left behind.
        if real:
            assert "cannot record to" in err and "free" in err, err[-2000:]
            assert re.search(r"about [\d.]+ (s|minutes) of take", err)  # said at the start
        ticks = int(out.split("stopped after ")[1].split()[0])
        dropped = int(out.split("dropped ")[1].split(",")[0])
        assert ticks + dropped > duration * 60 * 0.9  # the show ran its full length
        print(f"kept {said_poses} poses, {said_s} s; stderr: {err.strip().splitlines()}")
    finally:
        cleanup()
