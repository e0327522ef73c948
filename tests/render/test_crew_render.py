"""A crew on the stage (issue 33), offscreen through Mesa's EGL (real OpenGL): three
dancers in a line are three figures, left, centre and right, where their pelvises project;
every camera preset frames a line of eight (and a circle) whole, easing out to take them
in and back in without a jump; dancers who share an avatar share one read and one mesh;
a bad dancer avatar is refused naming the dancer; a solo show keeps the preset's framing;
trails and the HUD follow the crew; a crew tick reaches the stage through the window's
slot; G asks for the next formation; bench render times crews."""

from __future__ import annotations

import logging
from types import SimpleNamespace

import numpy as np
import pytest

from livedance.config import CrewConfig, DancerConfig, RenderConfig
from livedance.engine.pose import Pose
from livedance.errors import InputError
from livedance.features.phrases import PhraseTracker
from livedance.model.defaults import load_seed
from livedance.motion.motion import SmplMotion
from livedance.motion.rotations import matrix_to_quaternion
from livedance.render import stage as stage_mod
from livedance.render.bench import crew_bench
from livedance.render.camera import PRESETS, CameraRig, preset_view, view_proj
from livedance.render.offscreen import OffscreenStage
from livedance.render.stage import StageFrame, StageSettings, avatar_key
from livedance.render.themes import THEMES
from livedance.render.window import PoseSlot, StageWindow

W, H = 480, 270
SPACING = 1.8


@pytest.fixture(scope="module")
def dance():
    """A real dance (the CMU seed): joint positions (T, 24, 3) and rotations (T, 24, 4)."""
    m = SmplMotion.from_vector(load_seed("cmu05_02"))
    return m.joints().astype(np.float32), matrix_to_quaternion(m.rotations).astype(np.float32)


@pytest.fixture
def dark_floor(monkeypatch):
    """A theme whose floor grid is black, so the dancers are the only light."""
    monkeypatch.setitem(THEMES, "test", {**THEMES["neon"], "grid": (0.0, 0.0, 0.0)})
    return "test"


def placed(dance, frame: int, places) -> tuple:
    """The crew at `frame`: dancer k dances the seed 7 k frames on, its pelvis moved to
    places[k] (x, z) on the floor (stage space, as the engine hands them over)."""
    joints, quats = dance
    out = []
    for k, (x, z) in enumerate(places):
        f = (frame + 7 * k) % len(joints)
        p = joints[f].copy()
        p[:, [0, 2]] += np.array([x, z], np.float32) - p[0, [0, 2]]
        out.append((p, quats[f]))
    return tuple(out)


def line(n: int) -> list[tuple[float, float]]:
    return [((k - (n - 1) / 2) * SPACING, 0.0) for k in range(n)]


def circle(n: int) -> list[tuple[float, float]]:
    r = SPACING / (2 * np.sin(np.pi / n))
    return [(r * np.sin(2 * np.pi * k / n), r * np.cos(2 * np.pi * k / n)) for k in range(n)]


def crew_frame(crew, **kw) -> StageFrame:
    return StageFrame(crew[0][0], crew[0][1], crew=crew, **kw)


def settle(off, frame, n=45):
    for _ in range(n):  # the camera eases onto the crew (about a second)
        off.draw(frame, 1 / 30)
    return off.read()


def ndc(vp, pts):
    c = np.c_[pts, np.ones(len(pts))] @ vp.T
    return c[:, :3] / c[:, 3:4]


def column_blobs(img, level=40):
    """(start, end) pixel columns of each run of columns with a bright pixel."""
    cols = (img.max(axis=2) > level).any(axis=0)
    edges = np.flatnonzero(np.diff(np.r_[0, cols.astype(int), 0]))
    return list(zip(edges[::2], edges[1::2], strict=True))


@pytest.mark.requires("egl")
@pytest.mark.parametrize("avatar", ["mannequin", "capsules"])
def test_three_in_a_line_are_three_figures_left_centre_right(dance, dark_floor, avatar):
    crew = placed(dance, 60, line(3))
    off = OffscreenStage((W, H), StageSettings(theme=dark_floor, beat_accents=False, avatar=avatar))
    try:
        img = settle(off, crew_frame(crew))
        blobs = column_blobs(img)
        assert len(blobs) == 3, blobs
        # Each figure stands over its own pelvis: dancer 1 (x = -1.8) on the left.
        pel = ndc(off.stage.last_view_proj, np.array([c[0][0] for c in crew]))
        px = (pel[:, 0] + 1) / 2 * W
        assert px[0] < px[1] < px[2]
        for (a, b), x in zip(blobs, px, strict=True):
            assert a <= x <= b, (blobs, px)
            assert 15 < b - a < W / 3  # a figure, not a smear across the stage
        # Each figure is a standing body: tall, its pixels reach from head to feet.
        for a, b in blobs:
            rows = np.flatnonzero((img[:, a:b].max(axis=2) > 40).any(axis=1))
            assert rows[-1] - rows[0] > 0.3 * H
        # The dancers are drawn, not the whole picture (dark between them).
        gaps = [img[:, b1:a2].max() for (_, b1), (a2, _) in zip(blobs, blobs[1:], strict=False)]
        assert max(gaps) <= 40
    finally:
        off.release()


@pytest.mark.requires("egl")
@pytest.mark.parametrize("camera", PRESETS)
def test_every_preset_frames_a_line_of_eight_and_a_circle(dance, camera):
    off = OffscreenStage((320, 180), StageSettings(camera=camera, avatar="capsules"))
    try:
        for places in (line(8), circle(8)):
            crew = placed(dance, 30, places)
            pelvises = np.array([c[0][0] for c in crew])
            for i in range(60):  # two seconds of the camera (the orbit turns meanwhile)
                off.stage.rig.update(pelvises[0], i / 30, 1 / 30, crew=pelvises, aspect=16 / 9)
            off.draw(crew_frame(crew, time=2.0), 1 / 30)
            pts = np.concatenate([c[0] for c in crew])
            q = ndc(off.stage.last_view_proj, pts)
            assert np.all(np.abs(q[:, :2]) < 0.98), (camera, np.abs(q[:, :2]).max())
            assert np.all(np.abs(q[:, 2]) < 1.0)  # between the near and far planes
            # Framed, not lost in the distance: the crew spans much of the picture.
            span = q[:, 0].max() - q[:, 0].min()
            assert span > (0.8 if camera != "top" else 0.5), (camera, span)
        assert off.stage.rig.fit > 0
    finally:
        off.release()


def test_the_framing_eases_out_within_a_second_and_back_in_without_a_jump(dance):
    rig = CameraRig("front")
    pel = {n: np.array([c[0][0] for c in placed(dance, 0, line(n))]) for n in (2, 8)}

    def run(n, frames):
        out = []
        for _ in range(frames):
            v = rig.update(pel[n].mean(0), 0.0, 1 / 60, crew=pel[n])
            out.append(v.distance)
        return np.array(out)

    near = run(2, 240)[-1]
    out = run(8, 180)
    far = out[-1]
    assert far > near + 5  # a line of eight, 12.6 m wide, needs the camera much further back
    steps = np.abs(np.diff(np.r_[near, out]))
    assert steps.max() < 0.08 * (far - near)  # no cut: a few per cent a frame at most
    assert out[59] - near > 0.9 * (far - near)  # there within about a second
    back = run(2, 480)
    assert np.abs(np.diff(np.r_[far, back])).max() < 0.03 * (far - near)  # slower in
    assert back[-1] == pytest.approx(near, abs=0.05)
    # The target follows the crew's middle smoothly too.
    assert rig.target[[0, 2]] == pytest.approx(pel[2].mean(0)[[0, 2]], abs=0.05)


def test_a_solo_show_is_framed_by_the_preset_alone(dance):
    joints, _ = dance
    for name in PRESETS:
        rig = CameraRig(name)
        for i in range(200):
            v = rig.update(joints[i % len(joints)][0], i / 60, 1 / 60)
        assert rig.fit == 0.0
        assert v == preset_view(name, 199 / 60) or name == "orbit"
        assert v.distance == preset_view(name).distance
    # A crew that leaves the stage to one dancer comes back to exactly the solo framing.
    rig = CameraRig("front")
    pel = np.array([c[0][0] for c in placed(dance, 0, line(4))])
    for _ in range(120):
        rig.update(pel[0], 0.0, 1 / 60, crew=pel)
    assert rig.fit > 0
    for _ in range(900):
        v = rig.update(pel[0], 0.0, 1 / 60)
    assert rig.fit == 0.0 and v.distance == preset_view("front").distance


@pytest.mark.requires("egl")
def test_a_solo_frame_is_drawn_as_before(dance, dark_floor):
    """The solo path: the preset's camera on the dancer (the view the stage reports is
    the preset's own matrix), and a crew of one is the same picture as no crew."""
    joints, quats = dance
    off = OffscreenStage((W, H), StageSettings(theme=dark_floor, beat_accents=False))
    try:
        solo = settle(off, StageFrame(joints[60], quats[60]), 20)
        want, _ = view_proj(preset_view("front"), off.stage.rig.target, W / H)
        assert np.array_equal(off.stage.last_view_proj, want)
        one = off.render(StageFrame(joints[60], quats[60], crew=((joints[60], quats[60]),)))
        assert np.array_equal(solo, one)
        assert len(column_blobs(solo)) == 1
    finally:
        off.release()


@pytest.mark.requires("egl")
def test_dancers_who_share_an_avatar_share_one_read_and_one_mesh(dance, monkeypatch, dark_floor):
    reads: list[str] = []
    real = stage_mod.load_avatar

    def counted(spec, name=None):
        reads.append(str(spec))
        return real(spec, name)

    monkeypatch.setattr(stage_mod, "load_avatar", counted)
    male = str(stage_mod.DATA_DIR / "human-male.glb")  # the mannequin's file, spelled out
    own = ["", "mannequin-female", male, "capsules", "mannequin-female", ""]
    settings = StageSettings(theme=dark_floor, beat_accents=False, dancer_avatars=own)
    off = OffscreenStage((W, H), settings)
    try:
        # Read once each: the show's mannequin (the same file as `male`) and the female.
        assert sorted(reads) == ["mannequin", "mannequin-female"], reads
        assert set(off.stage.meshes) == {avatar_key("mannequin"), avatar_key("mannequin-female")}
        assert [off.stage.dancer_avatar(k) for k in range(6)] == [
            "mannequin",
            "mannequin-female",
            male,
            "capsules",
            "mannequin-female",
            "mannequin",
        ]
        crew = placed(dance, 60, line(6))
        img = settle(off, crew_frame(crew), 30)
        assert len(column_blobs(img)) == 6  # all six drawn, the capsule dancer too
        assert sorted(reads) == ["mannequin", "mannequin-female"]  # and nothing read again
        # The show's avatar changes (the A key) for those who dance the show's: dancer 1
        # and 6 become capsules, the others keep their own.
        off.stage.settings.avatar = "capsules"
        off.render(crew_frame(crew), 1 / 30)
        assert [off.stage.dancer_avatar(k) for k in (0, 1, 5)] == [
            "capsules",
            "mannequin-female",
            "capsules",
        ]
        assert avatar_key("mannequin") in off.stage.meshes  # dancer 3 still dances it
    finally:
        off.release()


@pytest.mark.requires("egl")
def test_a_dancer_avatar_that_cannot_dance_is_refused_naming_the_dancer(tmp_path, caplog):
    bad = tmp_path / "broken.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(InputError, match=r"\[crew.dancer.2\] avatar: .*broken.glb"):
        OffscreenStage((64, 64), StageSettings(avatar="capsules", dancer_avatars=["", str(bad)]))
    # Live, it is logged once and the dancer dances the show's avatar.
    off = OffscreenStage((64, 64), StageSettings(avatar="capsules"))
    try:
        caplog.set_level(logging.WARNING)
        off.stage.settings.dancer_avatars = ["", str(bad), str(bad)]
        p = np.zeros((24, 3), np.float32)
        crew = ((p, None), (p + 1, None), (p + 2, None))
        for _ in range(200):
            off.draw(crew_frame(crew), 1 / 30)
            if not off.stage._loading and off.stage.settings.dancer_avatars == ["", "", ""]:
                break
        warned = [r.getMessage() for r in caplog.records if "broken.glb" in r.getMessage()]
        assert len(warned) == 1 and "dancer 2, 3 dances the show's" in warned[0], warned
        assert off.stage.dancer_avatar(1) == "capsules"
    finally:
        off.release()


def test_crew_avatars_come_from_the_crew_config():
    crew = CrewConfig(dancers=3, dancer={"2": DancerConfig(avatar="mannequin-female")})
    s = StageSettings.from_config(RenderConfig(), crew=crew)
    assert s.dancer_avatars == ["", "mannequin-female", ""]
    assert StageSettings.from_config(RenderConfig()).dancer_avatars == []


def test_a_frame_refuses_a_crew_it_cannot_draw():
    p = np.zeros((24, 3), np.float32)
    with pytest.raises(ValueError, match="a crew of 9 dancers: the stage draws at most 8"):
        StageFrame(p, crew=tuple((p, None) for _ in range(9)))
    with pytest.raises(ValueError, match=r"crew dancer 2: expected \(positions \(24, 3\)"):
        StageFrame(p, crew=((p, None), (p[:10], None)))


@pytest.mark.requires("egl")
def test_trails_and_the_hud_follow_the_crew(dance, dark_floor):
    joints, quats = dance
    # The crew walks downstage, 3 cm a frame: the same frames drawn with trails and without.
    frames = [placed(dance, i, [(x, 0.03 * i) for x, _ in line(3)]) for i in range(40)]
    img = {}
    for trails in (0, 30):
        off = OffscreenStage(
            (W, H),
            StageSettings(theme=dark_floor, beat_accents=False, hud=True, trail_length=trails),
        )
        try:
            for c in frames:
                off.draw(crew_frame(c), 1 / 30)
            img[trails] = off.read().astype(int)
            if trails:
                assert off.stage._trail_dancers == 3
                vp = off.stage.last_view_proj
                solo = off.render(StageFrame(joints[0], quats[0]), 1 / 30)
        finally:
            off.release()
    # The additive trails brighten pixels behind each of the three dancers.
    added = (img[30] - img[0]).max(axis=2) > 20
    px = (ndc(vp, np.array([c[0][0] for c in frames[-1]]))[:, 0] + 1) / 2 * W
    for x in px:
        assert added[:, int(max(x - 50, 0)) : int(min(x + 50, W))].sum() > 30, x
    # The HUD says how many dance: a longer line than a solo's.
    ends = [np.flatnonzero((im[0:20].max(axis=2) > 60).any(axis=0)).max() for im in (img[30], solo)]
    assert ends[0] > ends[1] + 30


def test_the_window_slot_hands_the_stage_the_whole_crew(dance):
    joints, quats = dance
    crew = tuple(
        Pose(0, joints[k], quats[k], joints[k][0], None, False, dancer=k + 1) for k in range(4)
    )
    lead = Pose(0, joints[0], quats[0], joints[0][0], None, False, dancer=1, crew=crew)
    engine = SimpleNamespace(
        stats=SimpleNamespace(held_frames=0, model_overruns=0, tick_intervals_ms=[16.7]),
        strained=lambda: False,
        ex=SimpleNamespace(info=SimpleNamespace(rms=0.1), phrases=PhraseTracker()),
        beat_in_bar=lambda: (1, 4),
        beat_phase=lambda: 0.0,
        bpm=lambda: 120.0,
        latency_frames=lambda: 3,
        fps=60.0,
    )
    slot = PoseSlot()
    slot(lead, engine)
    assert slot.frame is not None and len(slot.frame.crew) == 4
    assert all(np.array_equal(b[0], joints[k]) for k, b in enumerate(slot.frame.bodies))
    slot(crew[0], engine)  # a solo show: no crew
    assert slot.frame.crew == () and len(slot.frame.bodies) == 1


def test_the_g_key_asks_the_show_for_the_next_formation():
    assert StageWindow.KEYS["G"] == ("next_formation", None)
    assert "F" not in StageWindow.KEYS  # F stays fullscreen (handled before the table)


@pytest.mark.requires("egl")
def test_bench_render_times_a_crew_beside_one_dancer():
    res = crew_bench(frames=8, crews=(1, 3), size=(160, 90))
    assert set(res) == {"1", "3"}
    assert res["1"]["ratio_to_solo"] == 1.0
    assert all(r["frame_ms_p50"] > 0 and r["ratio_to_solo"] > 0 for r in res.values())
