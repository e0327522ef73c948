import bvhio
import numpy as np
import pytest

from livedance.errors import InputError
from livedance.motion.bvh import read_bvh
from livedance.motion.files import load_motion, save_motion
from livedance.motion.motion import SmplMotion
from livedance.motion.skeleton import SMPL_JOINT_NAMES, SMPL_PARENTS

RNG = np.random.default_rng(9)


def random_motion(t=50):
    poses = RNG.normal(scale=0.5, size=(t, 72))
    trans = np.cumsum(RNG.normal(scale=0.02, size=(t, 3)), 0) + [0, 0.9, 0]
    return SmplMotion.from_axis_angle(poses, trans, 60.0)


@pytest.mark.parametrize("unit", ["cm", "m"])
def test_round_trip_fk_within_1e4_m(tmp_path, unit):
    m = random_motion()
    save_motion(m, tmp_path / "m.bvh", unit=unit)
    back = load_motion(tmp_path / "m.bvh")
    assert len(back) == len(m) and back.fps == pytest.approx(60.0, abs=1e-4)
    assert np.abs(back.joints() - m.joints()).max() < 1e-4


def test_written_bvh_dialect_and_independent_parser(tmp_path):
    m = random_motion(20)
    save_motion(m, tmp_path / "m.bvh")
    text = (tmp_path / "m.bvh").read_text()
    assert text.startswith("HIERARCHY\nROOT pelvis\n{")
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" in text
    assert text.count("CHANNELS 3 Zrotation Yrotation Xrotation") == 23
    assert text.count("End Site") == 5  # head, two feet, two hands
    # An independent parser agrees on the hierarchy and, frame by frame, on FK (cm).
    root = bvhio.readAsHierarchy(str(tmp_path / "m.bvh"))
    joints = {j.Name: j for j, _, _ in root.layout()}
    assert set(joints) == set(SMPL_JOINT_NAMES)
    for k, name in enumerate(SMPL_JOINT_NAMES[1:], start=1):
        assert joints[name].Parent.Name == SMPL_JOINT_NAMES[SMPL_PARENTS[k]]
    bvh = bvhio.readAsBvh(str(tmp_path / "m.bvh"))
    assert bvh.FrameCount == 20
    ref = m.joints()
    for f in (0, 7, 19):
        root.loadPose(f)
        pos = np.array([list(joints[n].PositionWorld) for n in SMPL_JOINT_NAMES]) / 100.0
        assert np.abs(pos - ref[f]).max() < 1e-4


def test_reader_fk_matches_independent_parser_on_cmu(cmu_bvh_files):
    f = cmu_bvh_files[3]
    ours = read_bvh(f)
    assert ours.dropped_rest_frame  # subject 05's frame 0 is a T-pose: our frame k is its k+1
    pos, _ = ours.forward_kinematics()
    root = bvhio.readAsHierarchy(str(f))
    joints = {j.Name: j for j, _, _ in root.layout()}
    assert len(joints) == ours.skeleton.num_joints == 31
    for frame in (0, ours.num_frames // 2, ours.num_frames - 1):
        root.loadPose(frame + 1)
        ref = np.array([list(joints[n].PositionWorld) for n in ours.skeleton.names])
        assert np.abs(ref - pos[frame]).max() < 1e-3  # file units (~5.6 cm each)


def test_a_rest_pose_before_the_capture_is_detected_and_dropped(
    cmu_bvh_files, shared_data, tmp_path
):
    # Every subject-05 file starts with a one-frame T-pose (rotations whole degrees, mostly
    # 0): dropped, and the clip then starts without the ~1 m jump of the hands.
    for f in cmu_bvh_files:
        raw, ours = read_bvh(f, drop_rest_frame=False), read_bvh(f)
        assert ours.dropped_rest_frame and ours.num_frames == raw.num_frames - 1
        assert np.array_equal(ours.motion, raw.motion[1:])
    j = load_motion(cmu_bvh_files[3], fps=60.0).joints()
    first = np.linalg.norm(j[1] - j[0], axis=-1).max()
    assert first < 0.1, f"the first frame step still jumps {first:.2f} m"
    # The salsa has no such frame, and a clip that merely starts still is kept whole.
    salsa = shared_data / "motion" / "cmu_salsa" / "60_01.bvh"
    assert not read_bvh(salsa).dropped_rest_frame
    body = "0 0 0 0 0 0 0 0 0\n" * 2 + "1 2 3 30.5 -12.25 3.5 40.125 1.5 2.5\n"
    still = GOOD.split("MOTION")[0] + "MOTION\nFrames: 3\nFrame Time: 0.01\n" + body
    (tmp_path / "still.bvh").write_text(still)
    assert not read_bvh(tmp_path / "still.bvh").dropped_rest_frame


GOOD = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Leg
\t{
\t\tOFFSET 0 -10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -10 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.01
0 0 0 90 90 0 0 0 0
1 2 3 0 0 0 0 0 0
"""


def test_reader_channel_order_and_positions(tmp_path):
    f = tmp_path / "g.bvh"
    f.write_text(GOOD)
    b = read_bvh(f)
    assert b.num_frames == 2 and b.fps == pytest.approx(100)
    pos, _ = b.forward_kinematics()
    # Channels listed Z then X mean R = Rz @ Rx: X turns the leg back, then Z about its axis.
    assert np.allclose(pos[0, 1], [0, 0, -10], atol=1e-9)
    assert np.allclose(pos[1, 0], [1, 2, 3])


@pytest.mark.parametrize(
    "mutate,match",
    [
        (lambda s: s[: s.index("MOTION")], "no MOTION"),
        (lambda s: s.replace("Frames: 2", "Frames: 3"), "declares 3 frames"),
        (lambda s: s.replace("1 2 3 0 0 0 0 0 0", "1 2 3 0 0 0 0 0"), "frame 1 has 8 values"),
        (lambda s: s.replace("1 2 3 0", "1 nan 3 0"), "NaN/inf"),
        (lambda s: s.replace("1 2 3 0", "1 x 3 0"), "not numbers"),
        (lambda s: s.replace("OFFSET 0 -10 0", "OFFSET 0 ten 0", 1), "line 8: OFFSET"),
        (lambda s: s.replace("CHANNELS 3", "CHANNELS 4"), "line 9: CHANNELS says 4"),
        (
            lambda s: s.replace("Xrotation Yrotation\n\t\tEnd", "Xrotation Wrotation\n\t\tEnd"),
            "unknown channel",
        ),
        (lambda s: "garbage\n" + s, "not a BVH"),
        (lambda s: s.replace("\t}\n}\nMOTION", "\t}\nMOTION"), "unclosed"),
    ],
)
def test_bad_bvh_is_a_clear_error(tmp_path, mutate, match):
    f = tmp_path / "bad.bvh"
    f.write_text(mutate(GOOD))
    with pytest.raises(InputError, match=match) as err:
        read_bvh(f)
    assert str(f) in str(err.value)


def test_truncated_cmu_file_is_reported(tmp_path, cmu_bvh_files):
    data = cmu_bvh_files[1].read_bytes()
    f = tmp_path / "cut.bvh"
    f.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated|values, expected"):
        read_bvh(f)


def _run_cli(*args):
    from helpers import run_cli

    return run_cli(*args, check=False, timeout=60)


def test_a_frame_time_that_would_make_gigabytes_is_refused_before_the_work(tmp_path):
    # 2 frames at Frame Time 100000 made convert resample to 12 million frames (3 GB).
    f = tmp_path / "slow.bvh"
    f.write_text(GOOD.replace("Frame Time: 0.01", "Frame Time: 100000"))
    with pytest.raises(InputError, match=r"slow.bvh: line \d+: Frame Time 100000 s is out of"):
        read_bvh(f)
    proc = _run_cli("convert", f, "--out", tmp_path / "out", "-q")
    assert proc.returncode == 3 and "Frame Time 100000 s" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr) < 500


def test_the_output_length_is_bounded_before_retargeting(tmp_path):
    from livedance.motion.retarget import MAX_OUTPUT_FRAMES, retarget_bvh

    rows = "\n".join(["0 0 0 0 0 0 0 0 0"] * 30_000)
    head = GOOD[: GOOD.index("Frames:")]
    f = tmp_path / "long.bvh"  # 30,000 frames 10 s apart: 18 million frames at 60 fps
    f.write_text(head + f"Frames: 30000\nFrame Time: 10\n{rows}\n")
    bvh = read_bvh(f)
    with pytest.raises(InputError, match=f"long.bvh: 30000 frames .* at most {MAX_OUTPUT_FRAMES}"):
        retarget_bvh(bvh, {"pelvis": "Hips", "left_hip": "Leg"}, fps=60, where=str(f))


def test_joints_frames_and_channels_are_bounded_and_messages_stay_short(tmp_path):
    from livedance.motion.bvh import MAX_JOINTS, MAX_VALUES

    joint = "\tJOINT J{k}\n\t{{\n\t\tOFFSET 0 1 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n"
    joint += "\t\tEnd Site\n\t\t{{\n\t\t\tOFFSET 0 1 0\n\t\t}}\n\t}}\n"
    many = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition Zposition\n"
    many += "".join(joint.format(k=k) for k in range(MAX_JOINTS + 500))
    many += "}\nMOTION\nFrames: 0\nFrame Time: 0.01\n"
    f = tmp_path / "many.bvh"
    f.write_text(many)
    with pytest.raises(InputError, match=f"many.bvh: line \\d+: more than {MAX_JOINTS} joints"):
        read_bvh(f)
    proc = _run_cli("info", f)
    assert proc.returncode == 3 and "more than" in proc.stderr and len(proc.stderr) < 300
    # Under the bound, a skeleton no map fits is named by its first joints, not all of them.
    f.write_text(many.split("\tJOINT J599\n")[0] + "}\nMOTION\nFrames: 0\nFrame Time: 0.01\n")
    proc = _run_cli("convert", f, "--out", tmp_path / "out", "-q")
    assert proc.returncode == 3 and "no built-in joint map" in proc.stderr, proc.stderr[-500:]
    assert "J10, ... (600 joints)" in proc.stderr and len(proc.stderr) < 600
    f.write_text(GOOD.replace("Frames: 2", f"Frames: {MAX_VALUES}"))
    with pytest.raises(InputError, match=f"{MAX_VALUES} frames of 9 channels: at most"):
        read_bvh(f)
    f.write_text(
        GOOD.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 7 " + "Xrotation " * 7)
    )
    with pytest.raises(InputError, match="7 CHANNELS; a joint has at most 6"):
        read_bvh(f)
