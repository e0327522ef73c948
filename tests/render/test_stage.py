"""The stage renderer offscreen through Mesa's EGL (real OpenGL, no display): the dancer
is drawn where FK projects it, for several cameras, through the keystone warp; dimmer,
blackout, MSAA, shader errors with file:line and hot reload keeping the last good
program."""

import os
import shutil

import numpy as np
import pytest

from livedance.model.defaults import load_seed
from livedance.motion.motion import SmplMotion
from livedance.render.keystone import homography
from livedance.render.offscreen import OffscreenStage
from livedance.render.shaders import SHADER_DIR, ShaderError, ShaderLibrary
from livedance.render.stage import StageFrame, StageSettings

pytestmark = pytest.mark.requires("egl")  # every test here draws offscreen

W, H = 480, 270


@pytest.fixture(scope="module")
def pose():
    return SmplMotion.from_vector(load_seed("cmu05_02")).joints()[60].astype(np.float32)


def settle(off, pose, n=240):
    img = None
    for _ in range(n):  # let the camera ease onto the preset and the dancer
        off.draw(StageFrame(pose), 1 / 30)
    img = off.read()
    return img


def edit_line(path, line, text, mtime):
    """Replace one line of a shader file and give it a distinct mtime (hot reload)."""
    src = path.read_text().splitlines()
    src[line - 1] = text
    path.write_text("\n".join(src) + "\n")
    os.utime(path, (mtime, mtime))


def line_of(path, needle):
    return next(i for i, t in enumerate(path.read_text().splitlines()) if needle in t) + 1


def project(off, p):
    vp = off.stage.last_view_proj
    c = np.c_[p, np.ones(len(p))] @ vp.T
    ndc = c[:, :2] / c[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * W, (1 - ndc[:, 1]) / 2 * H]


def lit_near(img, xy, r=2):
    x, y = int(round(xy[0])), int(round(xy[1]))
    patch = img[max(0, y - r) : y + r + 1, max(0, x - r) : x + r + 1]
    return patch.max()


@pytest.mark.parametrize("camera", ["front", "three_quarter", "top"])
def test_silhouette_is_where_fk_projects_it(pose, camera):
    off = OffscreenStage((W, H), StageSettings(camera=camera, beat_accents=False))
    try:
        img = settle(off, pose)
        px = project(off, pose)
        assert np.all((px[:, 0] > 0) & (px[:, 0] < W) & (px[:, 1] > 0) & (px[:, 1] < H))
        lit = [lit_near(img, q) for q in px]
        assert min(lit) > 60, f"joints not drawn where projected: {lit}"
        # The background well away from the dancer is dark (black sky above the floor).
        lo = np.floor(px.min(0)).astype(int) - 40
        hi = np.ceil(px.max(0)).astype(int) + 40
        mask = np.ones((H, W), bool)
        mask[max(lo[1], 0) : hi[1], max(lo[0], 0) : hi[0]] = False
        far = img[mask]
        assert np.percentile(far.max(axis=1), 90) < 40
        # And the dancer is a figure, not a full-screen fill: few pixels are bright.
        assert (img.max(axis=2) > 60).mean() < 0.2
    finally:
        off.release()


def test_keystone_moves_the_picture_by_the_homography_and_blacks_the_outside(pose):
    corners = [0.15, 0.1, 0.9, 0.0, 1.0, 1.0, 0.05, 0.85]
    off = OffscreenStage((W, H), StageSettings(beat_accents=False, keystone=corners))
    try:
        img = settle(off, pose)
        hmat = homography(corners)
        px = project(off, pose)
        uv = np.c_[px[:, 0] / W, 1 - px[:, 1] / H, np.ones(len(px))] @ hmat.T
        warped = np.c_[uv[:, 0] / uv[:, 2] * W, (1 - uv[:, 1] / uv[:, 2]) * H]
        assert min(lit_near(img, q) for q in warped) > 60
        # Outside the quad (left of the bottom-left corner's x at the bottom) is black.
        assert img[H - 3 :, : int(0.12 * W)].max() < 5
    finally:
        off.release()


def test_dimmer_and_blackout(pose):
    off = OffscreenStage((W, H), StageSettings(beat_accents=False))
    try:
        full = settle(off, pose, 60).astype(float)
        off.stage.settings.dimmer = 0.5
        half = off.render(StageFrame(pose), 1 / 30).astype(float)
        bright = full.max(axis=2) > 100
        assert np.median(half[bright].max(axis=1) / full[bright].max(axis=1)) == pytest.approx(
            0.5, abs=0.05
        )
        off.stage.settings.blackout = True
        assert off.render(StageFrame(pose), 1 / 30).max() == 0
    finally:
        off.release()


def test_msaa_path_and_trails_and_hud_render(pose):
    off = OffscreenStage((W, H), StageSettings(trail_length=30, hud=True), samples=4)
    try:
        assert off.stage.samples == 4
        motion = SmplMotion.from_vector(load_seed("cmu05_02")).joints().astype(np.float32)
        for i in range(60):
            img = off.render(
                StageFrame(motion[i], beat_phase=(i % 20) / 20, bpm=123.0, fps=60.0), 1 / 60
            )
        px = project(off, motion[59])
        assert min(lit_near(img, q) for q in px) > 60
        assert img[2:12, 2:120].max() > 60  # the HUD text, top left
    finally:
        off.release()


def test_shader_error_names_file_and_line_and_reload_keeps_the_last_good(tmp_path, pose):
    d = tmp_path / "shaders"
    shutil.copytree(SHADER_DIR, d)
    off = OffscreenStage((W, H), StageSettings(beat_accents=False, avatar="capsules"), shader_dir=d)
    try:
        good = settle(off, pose, 30)
        line = line_of(d / "body.glsl", "float rim")
        edit_line(
            d / "body.glsl", line, "    float rim = pow(1.0 - max(dot(n, view), 0.0), 2.5) +;", 1
        )
        assert off.stage.shaders.reload_changed() == []
        err = off.stage.shaders.last_error
        assert f"body.glsl:{line}:" in err and "fragment" in err
        again = off.render(StageFrame(pose), 1 / 30)  # the last good program still draws
        assert np.abs(again.astype(int) - good.astype(int)).max() < 30
        # A fresh library on the broken file raises with the same location.
        with pytest.raises(ShaderError, match=rf"body.glsl:{line}:"):
            ShaderLibrary(off.ctx, d).get("body")
        # Fixing the file swaps the new program in.
        edit_line(
            d / "body.glsl", line, "    float rim = pow(1.0 - max(dot(n, view), 0.0), 2.5);", 2
        )
        assert off.stage.shaders.reload_changed() == ["body"]
        with pytest.raises(ShaderError, match="nope.glsl: shader file not found"):
            ShaderLibrary(off.ctx, d).get("nope")
    finally:
        off.release()


def test_error_in_an_included_file_names_it_and_edits_to_it_reload(tmp_path, pose):
    d = tmp_path / "shaders"
    shutil.copytree(SHADER_DIR, d)
    off = OffscreenStage((W, H), StageSettings(beat_accents=False, avatar="capsules"), shader_dir=d)
    try:
        settle(off, pose, 5)
        line = line_of(d / "stage.glsl", "return u_warp")
        edit_line(d / "stage.glsl", line, "    return u_warp * clip +;", 1)
        assert off.stage.shaders.reload_changed() == []
        assert f"stage.glsl:{line}:" in off.stage.shaders.last_error
        edit_line(d / "stage.glsl", line, "    return u_warp * clip;", 2)
        assert set(off.stage.shaders.reload_changed()) >= {"body", "floor"}
        assert off.render(StageFrame(pose), 1 / 30).max() > 60
    finally:
        off.release()


def test_a_lower_render_scale_draws_the_same_picture_upscaled_and_the_hud_sharp(pose):
    """The frame budget's dynamic resolution: drawn at half size and stretched over the
    window, the figure covers the same pixels as at full size; the HUD is drawn after the
    stretch, at full resolution."""
    off = OffscreenStage((W, H), StageSettings(beat_accents=False))
    try:
        full = settle(off, pose, 60).max(axis=2) > 60
        for _ in range(5):
            off.stage.draw_scaled(StageFrame(pose), off.fbo, (W, H), 0.5, 1 / 30)
        half = off.read().max(axis=2) > 60
        assert off.stage.size == (W // 2, H // 2)  # it did draw at half size
        assert full.sum() > 200
        iou = (full & half).sum() / (full | half).sum()
        assert iou > 0.6, iou
        off.stage.settings.hud = True
        hud = {}
        for scale in (1.0, 0.5):
            off.stage.draw_scaled(StageFrame(pose, bpm=123.0, fps=60.0), off.fbo, (W, H), scale)
            hud[scale] = off.read()[0:24, 0:300].max(axis=2) > 60
        assert hud[1.0].sum() > 50
        # The same text pixels at either scale: not smeared by the stretch.
        assert (hud[1.0] & hud[0.5]).sum() / (hud[1.0] | hud[0.5]).sum() > 0.9
        off.stage.draw_scaled(StageFrame(pose), off.fbo, (W, H), 1.0)
        assert off.stage.size == (W, H)
    finally:
        off.release()


def test_the_hud_line_shows_the_bar_in_the_phrase_and_a_new_section(pose):
    from livedance.render.stage import hud_text

    assert "beat -/- bar -/-" in hud_text(StageFrame(pose))  # no bar or phrase yet
    f = StageFrame(pose, bpm=124.0, beat_in_bar=2, bar_in_phrase=3, phrase_bars=8)
    assert "beat 2/4 bar 3/8  latency" in hud_text(f)
    f = StageFrame(pose, bar_in_phrase=1, new_section=True)
    assert "bar 1/8!  latency" in hud_text(f) and len(hud_text(f)) <= 256
