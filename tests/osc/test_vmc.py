"""The VMC profile, read by an independent parser (liblo's oscdump) and by a VMC reader
written here from the protocol's spec (not from our encoder)."""

import socket
import struct
import subprocess

import numpy as np
import pytest
from helpers import livedance_cmd, udp_port_taken, wait_until

from livedance.engine.pose import Pose
from livedance.motion.kinematics import forward_kinematics
from livedance.motion.rotations import axis_angle_to_matrix, matrix_to_quaternion
from livedance.motion.skeleton import SMPL_JOINT_NAMES
from livedance.osc.encode import MAX_DATAGRAM, VMC_BONES, PoseEncoder

UNITY_BONES = {
    "Hips",
    "Spine",
    "Chest",
    "UpperChest",
    "Neck",
    "Head",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
    "LeftToes",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
    "RightToes",
    "LeftShoulder",
    "LeftUpperArm",
    "LeftLowerArm",
    "LeftHand",
    "RightShoulder",
    "RightUpperArm",
    "RightLowerArm",
    "RightHand",
}


def read_vmc(datagrams):
    """A minimal VMC Performer reader (spec: OSC bundles of /VMC/Ext/... messages)."""

    def string(d, i):
        j = d.index(b"\0", i)
        return d[i:j].decode(), (j + 4) & ~3

    out = {"bones": {}}
    for d in datagrams:
        assert d.startswith(b"#bundle\0")
        i = 16
        while i < len(d):
            (n,) = struct.unpack_from(">i", d, i)
            m = d[i + 4 : i + 4 + n]
            i += 4 + n
            addr, k = string(m, 0)
            tags, k = string(m, k)
            args = []
            for t in tags[1:]:
                if t == "s":
                    s, k = string(m, k)
                    args.append(s)
                else:
                    args.append(struct.unpack_from(">i" if t == "i" else ">f", m, k)[0])
                    k += 4
            if addr == "/VMC/Ext/Bone/Pos":
                out["bones"][args[0]] = np.array(args[1:])
            elif addr == "/VMC/Ext/Root/Pos":
                out["root"] = (args[0], np.array(args[1:]))
            else:
                out[addr] = args
    return out


def pose_with_left_arm_raised():
    rots = np.tile(np.eye(3), (24, 1, 1))
    # SMPL's left shoulder: rest arm along +x; turning about +z by 90 degrees raises it.
    rots[SMPL_JOINT_NAMES.index("left_shoulder")] = axis_angle_to_matrix(
        np.array([0.0, 0.0, np.pi / 2])
    )
    trans = np.array([0.3, 0.92, -0.5])
    pos, _ = forward_kinematics(rots[None], trans[None])
    return pos[0].astype(np.float32), matrix_to_quaternion(rots).astype(np.float32), trans


def unity_world(bones, root):
    """Forward kinematics in Unity's frame from the VMC message's local poses."""
    from scipy.spatial.transform import Rotation

    parents = {
        "Hips": None,
        "Spine": "Hips",
        "Chest": "Spine",
        "UpperChest": "Chest",
        "Neck": "UpperChest",
        "Head": "Neck",
        "LeftShoulder": "UpperChest",
        "LeftUpperArm": "LeftShoulder",
        "LeftLowerArm": "LeftUpperArm",
        "LeftHand": "LeftLowerArm",
    }
    world = {}
    for name in parents:
        p, q = bones[name][:3], Rotation.from_quat(bones[name][3:])
        par = parents[name]
        if par is None:
            world[name] = (root[:3] + p, q)
        else:
            pp, pq = world[par]
            world[name] = (pp + pq.apply(p), pq * q)
    return world


def test_vmc_frames_carry_every_bone_in_unity_frame_and_fit_a_datagram():
    pos, quats, trans = pose_with_left_arm_raised()
    enc = PoseEncoder("vmc")
    grams = [bytes(d) for d in enc.encode(Pose(5, pos, quats, trans, None, False, 1.25, 0.0))]
    assert len(grams) == 2 and all(len(d) <= MAX_DATAGRAM for d in grams)
    v = read_vmc(grams)
    assert v["/VMC/Ext/OK"] == [1, 3, 0, 1] and abs(v["/VMC/Ext/T"][0] - 1.25) < 1e-6
    assert set(v["bones"]) == UNITY_BONES == set(VMC_BONES.values())
    name, root = v["root"]
    assert name == "root" and np.allclose(root[:3], [-0.3, 0.0, -0.5], atol=1e-6)
    for b in v["bones"].values():
        assert abs(np.linalg.norm(b[3:]) - 1) < 1e-5  # unit quaternions
    # The raised left arm: in Unity (left-handed, y up, the avatar facing +z) the left
    # hand is above the left shoulder, on the avatar's left (-x).
    w = unity_world(v["bones"], root)
    shoulder, hand = w["LeftUpperArm"][0], w["LeftHand"][0]
    assert hand[1] - shoulder[1] > 0.4  # up
    assert shoulder[0] < w["Hips"][0][0]  # the avatar's left side is -x in Unity
    assert abs(hand[0] - shoulder[0]) < 0.05  # straight up, not out to the side
    # Held or frozen: tracking 0.
    v = read_vmc(
        [
            bytes(d)
            for d in enc.encode(Pose(6, pos, quats, trans, None, False, 1.3, 0.0), tracking=False)
        ]
    )
    assert v["/VMC/Ext/OK"][3] == 0


@pytest.mark.requires("liblo")
def test_vmc_stream_from_a_show_is_read_by_oscdump(tiny_model, tmp_path):

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    log = (tmp_path / "dump.txt").open("w")
    dump = subprocess.Popen(["oscdump", "-L", str(port)], stdout=log, stderr=subprocess.DEVNULL)
    try:
        assert wait_until(lambda: udp_port_taken(port), 10)  # oscdump listens
        proc = subprocess.run(
            livedance_cmd(
                "run",
                "--input",
                "demo",
                "--model",
                str(tiny_model),
                "--no-window",
                "-q",
                "--duration",
                "3",
                "--osc",
                f"127.0.0.1:{port}/vmc",
                "--set",
                "osc.control_port=0",
            ),
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        ticks = int(proc.stdout.split("stopped after ")[1].split()[0])

        def oks() -> int:
            return (tmp_path / "dump.txt").read_text().count(" /VMC/Ext/OK iiii ")

        wait_until(lambda: oks() >= ticks, 5)  # oscdump has written what it received
    finally:
        dump.terminate()
        dump.wait(10)
        log.close()
    lines = (tmp_path / "dump.txt").read_text().splitlines()
    oks = [ln for ln in lines if " /VMC/Ext/OK iiii " in ln]
    assert len(oks) >= 0.98 * ticks  # one frame per tick: 60 a second
    bones = [ln for ln in lines if " /VMC/Ext/Bone/Pos sfffffff " in ln]
    assert len(bones) >= 0.98 * ticks * 22
    assert any(
        ' /VMC/Ext/Bone/Pos sfffffff "LeftUpperArm"' in ln or " LeftUpperArm " in ln for ln in bones
    )
