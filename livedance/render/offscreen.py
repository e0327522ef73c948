"""Offscreen rendering through EGL (no display): a context, frames of a motion to RGB
arrays, PNG files, and video (a PNG sequence, or MP4 with the music when ffmpeg exists).

On Mesa's software renderer (llvmpipe) a context loads Mesa's LLVM into the process; triton
(which torch imports when an optimizer is made, through torch._dynamo) brings another, and
importing it once an EGL context has existed segfaults. No command does both in one process;
a script that renders and trains should do one of them in a child process."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from livedance.errors import InputError
from livedance.render.stage import StageFrame, StageRenderer, StageSettings


def egl_context():
    import moderngl

    try:
        return moderngl.create_context(standalone=True, backend="egl")
    except Exception as exc:  # noqa: BLE001 - any backend failure is "no OpenGL"
        raise InputError(
            f"offscreen OpenGL (EGL) is not available: {exc}. Install Mesa's "
            "EGL (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri)"
        ) from None


class OffscreenStage:
    """A StageRenderer drawing into its own framebuffer; `render` returns RGB uint8 (H, W, 3)
    with row 0 at the top."""

    def __init__(
        self,
        size=(1280, 720),
        settings: StageSettings | None = None,
        ctx=None,
        shader_dir=None,
        samples: int | None = None,
    ) -> None:
        self.ctx = ctx or egl_context()
        self.size = (int(size[0]), int(size[1]))
        self.stage = StageRenderer(
            self.ctx, self.size, settings, shader_dir=shader_dir, samples=samples
        )
        self.fbo = self.ctx.framebuffer(
            color_attachments=[self.ctx.renderbuffer(self.size, 4)],
            depth_attachment=self.ctx.depth_renderbuffer(self.size),
        )

    def draw(self, frame: StageFrame, dt: float | None = None) -> None:
        self.stage.draw(frame, self.fbo, dt)

    def read(self) -> np.ndarray:
        raw = self.fbo.read(components=3, alignment=1)
        img = np.frombuffer(raw, np.uint8).reshape(self.size[1], self.size[0], 3)
        return img[::-1].copy()

    def render(self, frame: StageFrame, dt: float | None = None) -> np.ndarray:
        self.draw(frame, dt)
        return self.read()

    def release(self) -> None:
        self.stage.release()
        self.fbo.release()
        self.ctx.release()


def save_png(img: np.ndarray, path: str | Path) -> None:
    from PIL import Image

    Image.fromarray(img).save(path)


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise InputError(f"--size {text!r}: width and height must be 16..8192")
    return w, h


def render_motion_frames(
    joints: np.ndarray,
    fps: float,
    size,
    settings: StageSettings,
    beats: np.ndarray | None = None,
    warmup: bool = True,
    quats: np.ndarray | None = None,
):
    """Yield (index, RGB image) for every frame of `joints` (T, 24, 3). The camera eases and
    follows as it would live; `warmup` settles it on the first pose before frame 0.
    `quats` (T, 24, 4), the local rotations, pose an avatar with its limbs' twist."""
    off = OffscreenStage(size, settings)
    try:
        dt = 1.0 / fps
        beat_t = np.asarray(beats if beats is not None else [], float)
        if warmup:
            for _ in range(int(3 * fps)):
                off.stage.rig.update(joints[0][0], 0.0, dt)
        for i in range(len(joints)):
            t = i / fps
            phase = 0.0
            if len(beat_t):
                k = np.searchsorted(beat_t, t, side="right") - 1
                if 0 <= k < len(beat_t) - 1:
                    phase = (t - beat_t[k]) / max(beat_t[k + 1] - beat_t[k], 1e-3)
            q = None if quats is None else quats[i]
            yield i, off.render(StageFrame(joints[i], q, beat_phase=phase, time=t), dt)
    finally:
        off.release()


def write_video(
    joints: np.ndarray,
    fps: float,
    out: str | Path,
    size,
    settings: StageSettings,
    music: str | Path | None = None,
    beats: np.ndarray | None = None,
    quats: np.ndarray | None = None,
) -> str:
    """Write OUT.mp4 (ffmpeg, H.264, music muxed in) or, for any other OUT, a folder of
    PNG frames. Returns a one-line description of what was written."""
    out = Path(out)
    if out.suffix.lower() in (".mp4", ".mov", ".mkv"):
        ffmpeg = shutil.which("ffmpeg")
        if ffmpeg is None:
            raise InputError(
                f"{out}: writing video needs ffmpeg, which is not installed; "
                "give a folder instead to get a PNG sequence"
            )
        w, h = size
        cmd = [
            ffmpeg,
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{w}x{h}",
            "-r",
            str(fps),
            "-i",
            "-",
        ]
        if music:
            cmd += ["-i", str(music), "-map", "0:v", "-map", "1:a", "-c:a", "aac", "-shortest"]
        cmd += ["-c:v", "libx264", "-pix_fmt", "yuv420p", "-preset", "veryfast", str(out)]
        with tempfile.TemporaryFile() as err:
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=err)
            assert proc.stdin is not None  # stdin=PIPE
            n = 0
            try:
                for _, img in render_motion_frames(joints, fps, size, settings, beats, quats=quats):
                    proc.stdin.write(img.tobytes())
                    n += 1
            finally:
                proc.stdin.close()
                rc = proc.wait()
            if rc != 0:
                err.seek(0)
                raise InputError(f"{out}: ffmpeg failed: {err.read().decode(errors='replace')}")
        return f"{out}: {n} frames at {fps:g} fps" + (f", music {music}" if music else "")
    out.mkdir(parents=True, exist_ok=True)
    n = 0
    for i, img in render_motion_frames(joints, fps, size, settings, beats, quats=quats):
        save_png(img, out / f"frame_{i:06d}.png")
        n += 1
    return f"{out}/frame_NNNNNN.png: {n} frames at {fps:g} fps"


def contact_sheet(
    joints: np.ndarray,
    fps: float,
    frames: list[int],
    settings: StageSettings,
    tile=(360, 270),
    cols: int = 4,
    labels: list[str] | None = None,
) -> np.ndarray:
    """One RGB image of the poses at `frames` of `joints` (T, 24, 3), `cols` tiles a row,
    each drawn after the camera has followed the dance for the half second before it."""
    from PIL import Image, ImageDraw

    off = OffscreenStage(tile, settings)
    rows = -(-len(frames) // cols)
    sheet = Image.new("RGB", (tile[0] * cols, tile[1] * rows))
    dt = 1.0 / fps
    try:
        for n, f in enumerate(frames):
            for _ in range(int(fps)):  # settle the camera on where the dancer is
                off.stage.rig.update(joints[max(f - 30, 0)][0], 0.0, dt)
            img = None
            for k in range(max(f - 30, 0), f + 1):
                img = off.render(StageFrame(joints[k], time=k / fps), dt)
            assert img is not None  # the range above holds frame f at least
            tile_img = Image.fromarray(img)
            if labels:
                ImageDraw.Draw(tile_img).text((8, 8), labels[n], fill=(255, 255, 255))
            sheet.paste(tile_img, ((n % cols) * tile[0], (n // cols) * tile[1]))
    finally:
        off.release()
    return np.asarray(sheet)
