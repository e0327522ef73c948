"""The `livedance` command line, run in a real subprocess as a user runs it (`python -m
livedance`, the same entry point as the console script, whose install is checked here)."""

import json
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import bvhio
import numpy as np
import pytest
from helpers import run_cli as run

from livedance import __version__
from livedance.motion.bvh import read_bvh
from livedance.motion.npzfile import load_npz
from livedance.motion.skeleton import SMPL_JOINT_NAMES, SMPL_PARENTS


def test_console_script_is_installed():
    """Beside this interpreter (a venv's bin/, activated or not), else on PATH."""
    here = Path(sys.executable).parent
    script = shutil.which("livedance", path=str(here)) or shutil.which("livedance")
    assert script, f"pip install -e . must provide the livedance script (not in {here} or PATH)"
    out = subprocess.run([script, "--version"], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == f"livedance {__version__}", out.stderr


def test_version_and_help():
    assert run("--version").stdout.strip() == f"livedance {__version__}"
    top = run("--help").stdout
    for sub in ("convert", "info", "config"):
        assert sub in top
        assert "usage: livedance " + sub in run(sub, "--help").stdout


def test_usage_error_exit_code():
    proc = run("convert", check=False)
    assert proc.returncode == 2 and "required" in proc.stderr


def test_convert_every_cmu_bvh_to_npz_and_back(tmp_path, cmu_bvh_files):
    npz_dir, bvh_dir = tmp_path / "npz", tmp_path / "bvh"
    run("convert", *cmu_bvh_files, "--out", npz_dir, "-q")
    npzs = sorted(npz_dir.glob("*.npz"))
    assert [p.stem for p in npzs] == [p.stem for p in cmu_bvh_files]
    run("convert", *npzs, "--out", bvh_dir, "--format", "bvh", "-q")
    for src, npz in zip(cmu_bvh_files, npzs, strict=True):
        motion = load_npz(npz)
        source = read_bvh(src)
        assert motion.fps == 60.0
        assert abs(len(motion) - source.num_frames * 60 / source.fps) <= 1
        out = bvh_dir / (src.stem + ".bvh")
        # An independent parser finds the frame count, joint names and hierarchy (in its
        # file structure: its posed hierarchy, 4x slower, is read once, below).
        parsed = bvhio.readAsBvh(str(out))
        assert parsed.FrameCount == len(motion)
        assert parsed.FrameTime == pytest.approx(1 / 60, abs=1e-7)
        layout = [j for j, _, _ in parsed.Root.layout()]
        assert {j.Name for j in layout} == set(SMPL_JOINT_NAMES) and len(layout) == 24
        parent = {c.Name: j.Name for j in layout for c in j.Children}
        for k, name in enumerate(SMPL_JOINT_NAMES[1:], start=1):
            assert parent[name] == SMPL_JOINT_NAMES[SMPL_PARENTS[k]]
        # FK of the npz equals the written BVH's own FK (read by our reader, in cm).
        written = read_bvh(out)
        pos, _ = written.forward_kinematics()
        names = written.skeleton.names
        order = [names.index(n) for n in SMPL_JOINT_NAMES]
        assert np.abs(pos[:, order] / 100.0 - motion.joints()).max() < 1e-4
    # ...and so does the independent parser's FK, on one file, at a few frames.
    stored = np.load(npzs[5])["joints"]
    root = bvhio.readAsHierarchy(str(bvh_dir / (cmu_bvh_files[5].stem + ".bvh")))
    joints = {j.Name: j for j, _, _ in root.layout()}
    for k, name in enumerate(SMPL_JOINT_NAMES[1:], start=1):  # its posed hierarchy too
        assert joints[name].Parent.Name == SMPL_JOINT_NAMES[SMPL_PARENTS[k]]
    for f in (0, len(stored) // 2, len(stored) - 1):
        root.loadPose(f)
        ref = np.array([list(joints[n].PositionWorld) for n in SMPL_JOINT_NAMES]) / 100.0
        assert np.abs(ref - stored[f]).max() < 1e-4


def test_convert_pkl_to_bvh_and_fps(tmp_path):
    rng = np.random.default_rng(1)
    data = {
        "smpl_loss": 0.0,
        "smpl_poses": rng.normal(scale=0.2, size=(60, 72)),
        "smpl_scaling": np.array([2.0]),
        "smpl_trans": rng.normal(size=(60, 3)),
    }
    (tmp_path / "a.pkl").write_bytes(pickle.dumps(data))
    run("convert", tmp_path / "a.pkl", "--out", tmp_path / "a.npz", "--fps", "30")
    m = load_npz(tmp_path / "a.npz")
    assert m.fps == 30.0 and len(m) == 30
    assert np.allclose(m.trans[1], data["smpl_trans"][2] / 2.0, atol=1e-6)


def test_info_on_motion_and_audio(tmp_path, cmu_bvh_files, shared_data):
    out = json.loads(run("info", cmu_bvh_files[0], "--json").stdout)
    assert out["format"] == "BVH" and out["joints"] == 31 and out["retarget_map"] == "cmu"
    run("convert", cmu_bvh_files[0], "--out", tmp_path / "w.npz")
    out = json.loads(run("info", tmp_path / "w.npz", "--json").stdout)
    assert out["frames"] > 0 and out["fps"] == 60.0 and out["skeleton"].startswith("SMPL")
    audio = shared_data / "music" / "808kick120bpm.mp3"
    out = json.loads(run("info", audio, "--json").stdout)
    assert out["kind"] == "audio" and abs(out["duration_s"] - 10.0) < 0.1
    text = run("info", audio).stdout
    assert "sample_rate" in text and "44100" in text


@pytest.mark.parametrize(
    "content,name,code,match",
    [
        ("HIERARCHY\nROOT Hips\n{\n", "cut.bvh", 3, "cut.bvh: no MOTION section (file truncated?)"),
        (b"\x80\x04garbage", "bad.pkl", 3, "bad.pkl: not a readable AIST++"),
        ("x", "motion.txt", 3, "unsupported motion file type .txt"),
    ],
)
def test_bad_input_is_one_clear_line(tmp_path, content, name, code, match):
    f = tmp_path / name
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    proc = run("convert", f, "--out", tmp_path / "o.npz", check=False)
    assert proc.returncode == code
    assert match in proc.stderr and "Traceback" not in proc.stderr


def test_config_command_and_bad_config(tmp_path):
    out = run("config", "--set", "audio.sample_rate=44100").stdout
    assert "sample_rate = 44100" in out
    (tmp_path / "c.toml").write_text("[osc]\ncontrol_port = 70000\n")
    proc = run("config", "--config", tmp_path / "c.toml", check=False)
    assert proc.returncode == 4
    assert "c.toml: [osc] control_port: expected an integer from 0 to 65535" in proc.stderr


def test_output_in_a_missing_folder_is_a_clear_error(tmp_path, cmu_bvh_files):
    missing = tmp_path / "no" / "such"
    for args in (
        ["convert", cmu_bvh_files[1], "--out", missing / "x.npz"],
        ["export-motion", cmu_bvh_files[1], "--out", missing / "x.csv"],
    ):
        proc = run(*args, check=False)
        assert proc.returncode == 3, proc.stderr
        assert str(missing) in proc.stderr and "Traceback" not in proc.stderr


def test_bad_values_are_clear_errors_not_tracebacks(tmp_path, cmu_bvh_files):
    import numpy as np

    strings = tmp_path / "strings.npz"
    np.savez(strings, smpl_poses=np.array(["a"] * 72), smpl_trans=np.zeros((1, 3)), fps=60)
    cases = [
        (
            [
                "run",
                "--input",
                "demo:bogus",
                "--no-window",
                "-q",
                "--duration",
                "1",
                "--set",
                "osc.control_port=0",
            ],
            2,
            "unknown demo genre 'bogus'",
        ),
        (
            ["snapshot", cmu_bvh_files[1], "--out", tmp_path / "a.png", "--theme", "bogus"],
            2,
            "theme 'bogus'",
        ),
        (["info", strings], 3, "strings.npz: smpl_poses holds"),
        (["config", "--set", "render.keystone=[0,0,0,0,0,0,0,0]"], 4, "keystone"),
        (["config", "--set", "render.keystone=[nan,0,1,0,1,1,0,1]"], 4, "finite"),
        (
            ["run", "--no-window", "-q", "--duration", "1", "--set", "osc.control_host=999.1.1.1"],
            4,
            "'999.1.1.1' is not an IP address",
        ),
        (
            ["run", "--no-window", "-q", "--duration", "1", "--set", "osc.control_host="],
            4,
            "control_host: empty",
        ),
    ]
    for args, code, why in cases:
        proc = run(*args, check=False)
        assert proc.returncode == code and why in proc.stderr, (args, proc.stderr[-500:])
        assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("duration", ["nan", "-5", "0", "inf"])
def test_show_duration_must_be_positive_and_finite(duration):
    # nan never stopped the show; -5 and 0 ran one tick. Refused before anything starts.
    for command in ("run", "demo"):
        proc = run(command, "--no-window", "-q", "--duration", duration, check=False, timeout=60)
        assert proc.returncode == 2, (command, duration, proc.stderr[-500:])
        assert f"--duration {duration}: expected a positive, finite number" in proc.stderr
        assert "Traceback" not in proc.stderr


def test_info_without_a_file_is_a_command_line_error():
    proc = run("info", check=False)
    assert proc.returncode == 2 and "give FILE" in proc.stderr


def test_render_video_says_ffmpeg_is_missing_before_it_works(tmp_path):
    """With no ffmpeg on PATH an MP4 is refused at once (not after the dance is made)."""
    import os
    import time

    env = dict(os.environ, PATH=str(tmp_path))  # nothing to run there, ffmpeg included
    t0 = time.monotonic()
    proc = run(
        "render", tmp_path / "none.wav", "--video", tmp_path / "out.mp4", env=env, check=False
    )
    assert proc.returncode == 3 and "needs ffmpeg" in proc.stderr and "out.mp4" in proc.stderr
    assert time.monotonic() - t0 < 30
    assert not (tmp_path / "out.mp4").exists()


@pytest.mark.parametrize("fps", ["0", "nan", "-60", "inf", "1e308", "sixty"])
def test_convert_refuses_a_frame_rate_it_cannot_write(tmp_path, cmu_bvh_files, fps):
    # 0 and nan were ZeroDivisionError / ValueError tracebacks (rc 1)
    proc = run("convert", cmu_bvh_files[0], "--out", tmp_path / "x.npz", "--fps", fps, check=False)
    assert proc.returncode == 2 and "argument --fps" in proc.stderr, proc.stderr[-500:]
    assert "Traceback" not in proc.stderr and not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize(
    "key, value, why",
    [
        ("seed", "nope", "[crew.dancer.2] seed: 'nope' is not one of cmu05_02"),
        ("style", "tango", "[crew.dancer.2] style: style 'tango'"),
        ("seed", "12", "[crew.dancer.2] seed: expected a string"),
    ],
)
def test_a_crew_dancers_seed_or_style_is_checked_at_start(key, value, why):
    # a bad seed was a ValueError traceback; an unknown style was accepted and every
    # model step of the whole crew then failed, rc 0
    proc = run(
        "demo", "--no-window", "-q", "--duration", "1", "--set", "osc.control_port=0",
        "--set", "crew.dancers=2", "--set", f"crew.dancer.2.{key}={value}",
        check=False, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 4 and why in proc.stderr, proc.stderr[-500:]
    assert "Traceback" not in proc.stderr
