"""StageRenderer: draws one frame of the stage (the dancers, floor with contact shadows,
beat rings, trails, HUD) into any moderngl framebuffer, through a 4x MSAA buffer, with the
keystone warp and master dimmer as an output pass when they are not the identity. A
dancer is a skinned avatar (render/avatar.py, `StageSettings.avatar`) or the capsules;
a new avatar is read on a worker thread and replaces the old one when it is ready (a
file that cannot dance is refused once, and the current one stays).

A crew (`StageFrame.crew`, up to MAX_DANCERS) is drawn whole: each dancer in its own
avatar (`StageSettings.dancer_avatars`, "" = the show's), every avatar file read once and
its mesh uploaded once (the dancers that share it differ only in their bone matrices, one
draw each), the capsule dancers in one instanced draw, the contact shadows and beat rings
under everyone, trails behind everyone's hands and feet, and the camera framing them all
(render/camera.py)."""

from __future__ import annotations

import functools
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from livedance.config import MAX_DANCERS
from livedance.errors import InputError
from livedance.render import body
from livedance.render.avatar import (
    BUILTIN,
    CAPSULES,
    DATA_DIR,
    MAX_BONES,
    Avatar,
    joint_matrices,
    joint_matrices_many,
    load_avatar,
    simplified,
    world_rotations,
    world_rotations_from_positions,
    world_rotations_many,
)
from livedance.render.camera import CameraRig, view_proj
from livedance.render.keystone import IDENTITY, Keystone, warp_matrix
from livedance.render.shaders import ShaderLibrary
from livedance.render.themes import theme

ACCENT_DECAY = 6.0  # 1/s: how fast a beat flash fades
GL_CLIP_DISTANCE0 = 0x3000
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software")
DEFAULT_AVATAR = "mannequin"
# A crew's dancer smaller than this on screen is drawn with its avatar's far mesh (a third
# of the triangles: the vertex work, which a CPU rasteriser does on the drawing thread for
# every dancer, whatever its size); a solo dancer always with the whole mesh.
FAR_PIXELS = 400
FIGURE_HEIGHT = 1.8  # m
log = logging.getLogger(__name__)


def is_software(ctx) -> bool:
    """Whether the context rasterises on the CPU (Mesa llvmpipe and kin)."""
    name = ctx.info.get("GL_RENDERER", "").lower()
    return any(s in name for s in SOFTWARE_RENDERERS)


def default_samples(ctx) -> int:
    """4x MSAA on a GPU. On a software rasteriser (Mesa llvmpipe) 4x MSAA costs 3x the frame
    time at 1080p (measured 92 -> 29 FPS), so there the body's silhouette and the grid are
    anti-aliased in their shaders instead."""
    return 0 if is_software(ctx) else 4


@dataclass
class StageFrame:
    """What one rendered frame shows: the pose and what the HUD and accents need."""

    positions: np.ndarray  # (24, 3) metres
    # (24, 4) local SMPL rotations x y z w (the engine's); without them an avatar is
    # posed from the positions (no twist about the limbs)
    quats: np.ndarray | None = None
    beat_phase: float = 0.0  # 0..1 since the last beat
    bpm: float = 0.0
    beat_in_bar: int = 0  # 1..bar_beats, 0 while the bar is not known (HUD)
    bar_beats: int = 4
    fps: float = 0.0  # engine output rate (HUD)
    latency_ms: float = 0.0
    level: float = 0.0  # input RMS
    time: float = 0.0  # seconds (camera orbit)
    bar_in_phrase: int = 0  # 1..phrase_bars, 0 while no phrase has started (HUD)
    phrase_bars: int = 8
    new_section: bool = False  # the phrase is a section change's (HUD)
    # A crew's tick: every dancer's (positions, quats or None), dancer 1's first (the
    # `positions` and `quats` above); empty for a solo show
    crew: tuple[tuple[np.ndarray, np.ndarray | None], ...] = ()

    def __post_init__(self) -> None:
        if len(self.crew) > MAX_DANCERS:
            raise ValueError(
                f"a crew of {len(self.crew)} dancers: the stage draws at most {MAX_DANCERS}"
            )
        for k, member in enumerate(self.crew, start=1):
            if len(member) != 2 or np.shape(member[0]) != (24, 3):
                raise ValueError(
                    f"crew dancer {k}: expected (positions (24, 3), quats (24, 4) or None)"
                )

    @property
    def bodies(self) -> tuple[tuple[np.ndarray, np.ndarray | None], ...]:
        """Every dancer's (positions, quats), dancer 1's first (just one in a solo show)."""
        return self.crew or ((self.positions, self.quats),)


@dataclass
class StageSettings:
    """What the operator changes live (keys, OSC, MIDI)."""

    theme: str = "neon"
    camera: str = "front"
    beat_accents: bool = True
    trail_length: int = 0
    hud: bool = False
    dimmer: float = 1.0
    blackout: bool = False
    orbit: float = 0.0  # extra camera azimuth, radians
    keystone: list[float] = field(default_factory=lambda: list(IDENTITY))
    avatar: str = DEFAULT_AVATAR  # "mannequin", "mannequin-female", "capsules" or a file
    # A crew: dancer K's avatar at [K - 1] ([crew.dancer.K] avatar); "" or no entry: the
    # show's `avatar` above (which the A key and OSC change)
    dancer_avatars: list[str] = field(default_factory=list)

    @classmethod
    def from_config(cls, r, crew=None, **override) -> StageSettings:  # RenderConfig
        """From the config's [render] section and, given `crew` (its CrewConfig), each
        dancer's avatar; keyword arguments replace fields."""
        values = dict(
            theme=r.theme,
            camera=r.camera,
            beat_accents=r.beat_accents,
            trail_length=r.trail_length,
            hud=r.hud,
            dimmer=r.dimmer,
            keystone=list(r.keystone),
            avatar=getattr(r, "avatar", DEFAULT_AVATAR),
        )
        if crew is not None:
            values["dancer_avatars"] = [crew.of(k).avatar for k in range(1, crew.dancers + 1)]
        values.update(override)
        return cls(**values)


@functools.lru_cache(maxsize=64)
def avatar_key(spec: str) -> str:
    """What identifies an avatar's mesh: its file's real path (so a built-in's name and
    its file, or two spellings of one path, share one mesh); `capsules` for the capsules."""
    s = str(spec).strip()
    if s == CAPSULES:
        return CAPSULES
    path = DATA_DIR / BUILTIN[s] if s in BUILTIN else Path(s).expanduser()
    return str(path.resolve())


@dataclass
class _Gpu:
    """A mesh's vertex and index buffers, and its vertex array for the avatar program."""

    vbo: Any
    ibo: Any
    triangles: int
    cull: bool  # a closed surface: back faces are never seen
    vao: Any = None
    prog: Any = None  # the program `vao` was made for (a hot reload makes a new one)

    def release(self) -> None:
        for obj in (self.vao, self.vbo, self.ibo):
            if obj is not None:
                obj.release()
        self.vao = self.prog = None


def hud_text(frame: StageFrame) -> str:
    """The HUD's line: rate, tempo, beat in the bar, bar in the phrase ("!" on a new
    section's first bar), latency compensation, input level, the crew's size. At most
    256 cells."""
    bar = f"{frame.beat_in_bar}/{frame.bar_beats}" if frame.beat_in_bar else "-/-"
    phrase = f"{frame.bar_in_phrase}/{frame.phrase_bars}" if frame.bar_in_phrase else "-/-"
    # (compact: the line fits a 480-px-wide window at the HUD's smallest size)
    db = 20 * math.log10(max(frame.level, 1e-5))
    return (
        f"fps {frame.fps:.0f}  bpm {frame.bpm:.1f}  beat {bar} bar {phrase}"
        + ("!" if frame.new_section else "")
        + f"  latency {frame.latency_ms:.0f} ms  level {db:.0f} dB"
        + (f"  dancers {len(frame.crew)}" if len(frame.crew) > 1 else "")
    )[:256]


@dataclass
class _Mesh:
    """One avatar on the GPU, once however many dance it: its mesh, and the simplified
    one (avatar.simplified) a crew's dancers small on screen are drawn with."""

    avatar: Avatar
    near: _Gpu
    far: _Gpu

    def release(self) -> None:
        self.near.release()
        self.far.release()


def _read_avatar(spec: str) -> tuple[Avatar, Avatar]:
    """An avatar and its far mesh (both made off the drawing thread when read live)."""
    a = load_avatar(spec, spec)
    return a, simplified(a)


class _UnlockedDraw:
    """glDrawElements as a ctypes call, which releases the interpreter lock: a software
    rasteriser (Mesa llvmpipe) shades the vertices and bins the triangles of a draw on
    the calling thread, 5-20 ms for an avatar, and moderngl holds the lock meanwhile, so
    the engine's threads would wait. None of it where libGL's entry points are not found
    (moderngl's own call is used then)."""

    def __init__(self) -> None:
        import ctypes
        import ctypes.util

        self.ok = False
        for name in ("libGL.so.1", "libOpenGL.so.0", ctypes.util.find_library("GL")):
            if not name:
                continue
            try:
                lib = ctypes.CDLL(name)
                self._use = lib.glUseProgram
                self._bind = lib.glBindVertexArray
                self._draw = lib.glDrawElements
            except (OSError, AttributeError):
                continue
            for f in (self._use, self._bind, self._draw):
                f.restype = None
            self._use.argtypes = self._bind.argtypes = [ctypes.c_uint]
            self._draw.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.c_uint, ctypes.c_void_p]
            self.ok = True
            return

    def __call__(self, prog, vao, count: int) -> None:
        self._use(prog.glo)
        self._bind(vao.glo)
        self._draw(0x0004, count, 0x1405, None)  # GL_TRIANGLES, GL_UNSIGNED_INT
        self._bind(0)


def bone_matrices(avatar: Avatar, p: np.ndarray, q: np.ndarray | None) -> np.ndarray:
    """(B, 4, 4) `avatar`'s bone matrices (row-major) for a dancer at joint positions `p`
    (24, 3) with local rotations `q` (24, 4; None or not finite: from the positions)."""
    if q is not None and np.shape(q) == (24, 4) and np.all(np.isfinite(q)):
        world = world_rotations(q)
    else:
        world = world_rotations_from_positions(p)
    return joint_matrices(p, world)[avatar.bone_joint]


def _set(prog, name: str, value) -> None:
    # A uniform an edited shader no longer uses is optimised away: skip it, do not fail.
    u = prog.get(name, None)
    if u is not None:
        u.value = value


def _write(prog, name: str, data: bytes) -> None:
    u = prog.get(name, None)
    if u is not None:
        u.write(data)


def _stage_uniforms(prog, view_proj: bytes, warp: bytes, dimmer: float) -> None:
    """What every program including stage.glsl takes: camera, keystone warp, dimmer."""
    _write(prog, "u_view_proj", view_proj)
    _write(prog, "u_warp", warp)
    _set(prog, "u_dimmer", dimmer)


class StageRenderer:
    def __init__(
        self,
        ctx,
        size: tuple[int, int],
        settings: StageSettings | None = None,
        shader_dir=None,
        samples: int | None = None,
    ) -> None:
        import moderngl

        self.ctx = ctx
        self.settings = settings or StageSettings()
        theme(self.settings.theme)
        self.shaders = ShaderLibrary(ctx, shader_dir)
        self.rig = CameraRig(self.settings.camera)
        self.keystone = Keystone(self.settings.keystone)
        if samples is None:
            samples = default_samples(ctx)
        self.samples = max(0, min(int(samples), ctx.max_samples))
        self._mgl = moderngl
        verts, idx = body.capsule_mesh()
        self._mesh_vbo = ctx.buffer(verts.tobytes())
        self._mesh_ibo = ctx.buffer(idx.astype("i4").tobytes())
        # Room for a whole crew in every per-dancer buffer (segments, decals, rings, trails).
        self._seg = np.empty((MAX_DANCERS * body.N_SEGMENTS, 8), np.float32)
        self._seg_vbo = ctx.buffer(reserve=self._seg.nbytes, dynamic=True)
        # -1..1 square: the floor quad (scaled in its shader) and each decal's corners
        self._square_vbo = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], "f4").tobytes())
        self._decals = np.zeros((MAX_DANCERS * len(body.SHADOW_JOINTS), 4), np.float32)
        self._decal_vbo = ctx.buffer(reserve=self._decals.nbytes, dynamic=True)
        self._rings = np.zeros((MAX_DANCERS, 4), np.float32)
        self._ring_vbo = ctx.buffer(reserve=self._rings.nbytes, dynamic=True)
        self._roots = np.zeros((MAX_DANCERS, 2), np.float32)
        self._quad_vbo = ctx.buffer(np.array([0, 0, 1, 0, 0, 1, 1, 1], "f4").tobytes())
        self._trail_cap = 600
        n_tr = MAX_DANCERS * len(body.TRAIL_JOINTS)
        self._trail_hist = np.zeros((self._trail_cap, n_tr, 3), np.float32)
        self._trail_n = 0
        self._trail_dancers = 0  # whose trails the history holds (a new crew starts anew)
        self._trail_vbo = ctx.buffer(reserve=n_tr * self._trail_cap * 2 * 4 * 4, dynamic=True)
        self._hud_vbo = ctx.buffer(reserve=256 * 3 * 4, dynamic=True)
        self._font: tuple[Any, dict[str, int], float] | None = None
        self._vaos: dict[str, tuple[Any, Any]] = {}  # name: (program, vertex array)
        self._last_t: float | None = None
        self._accent = 0.0
        self._last_phase = 1.0
        self._ring = -1.0
        self.size = (0, 0)
        self._msaa = None
        self._warp_for: list[float] | None = None
        self._warp = b""
        # (size, texture, depth, framebuffer) of draw_scaled
        self._low: tuple[tuple[int, int], Any, Any, Any] | None = None
        # The avatars: the show's (the spec it was loaded from), each mesh once by its key
        # (avatar_key), and the ones being read (spec: (thread, result box)).
        self.avatar_spec = CAPSULES
        self.avatar_error: str | None = None  # why the last requested avatar was refused
        self._meshes: dict[str, _Mesh] = {}
        self._bones = np.zeros((MAX_BONES, 4, 4), np.float32)
        self._loading: dict[str, tuple[threading.Thread, list]] = {}
        self._unlocked = _UnlockedDraw()
        self.set_avatar(self.settings.avatar, wait=True)
        for k, spec in enumerate(self.settings.dancer_avatars, start=1):
            if spec and spec != CAPSULES and avatar_key(spec) not in self._meshes:
                try:
                    self._add_mesh(spec, *_read_avatar(spec))
                except InputError as exc:
                    raise InputError(f"[crew.dancer.{k}] avatar: {exc}") from None
        self.resize(size)

    # -- resources --
    def resize(self, size: tuple[int, int]) -> None:
        w, h = int(size[0]), int(size[1])
        if (w, h) == self.size:
            return
        if self._msaa is not None:
            self._msaa.release()
            self._msaa = None
        ctx = self.ctx
        if self.samples > 1:
            self._msaa = ctx.framebuffer(
                color_attachments=[ctx.renderbuffer((w, h), 4, samples=self.samples)],
                depth_attachment=ctx.depth_renderbuffer((w, h), samples=self.samples),
            )
        self.size = (w, h)

    # -- the avatars --
    @property
    def avatar(self) -> Avatar | None:
        """The show's avatar (None: the capsules)."""
        mesh = self._meshes.get(avatar_key(self.avatar_spec))
        return None if mesh is None else mesh.avatar

    @property
    def meshes(self) -> dict[str, Avatar]:
        """Every avatar on the GPU, by avatar_key: each is read and uploaded once."""
        return {k: m.avatar for k, m in self._meshes.items()}

    def set_avatar(self, spec: str, wait: bool = False) -> None:
        """Dance `spec` (see StageSettings.avatar). `wait`: read it now and raise
        InputError if it cannot dance; else it is read on a worker thread and shown when
        ready, and a refusal is logged once and leaves the current avatar."""
        spec = str(spec)
        if spec == CAPSULES or avatar_key(spec) in self._meshes:
            self._show_avatar(spec)
        elif wait:
            self._add_mesh(spec, *_read_avatar(spec))
            self._show_avatar(spec)
        else:
            self._request(spec)

    def _request(self, spec: str) -> None:
        """Read `spec` on a worker thread (once, however many ask for it meanwhile)."""
        if spec in self._loading:
            return
        box: list = []

        def work() -> None:
            try:
                box.append(_read_avatar(spec))
            except InputError as exc:
                box.append(exc)
            except Exception as exc:  # noqa: BLE001 - any failure of a user's file
                box.append(InputError(f"{spec}: cannot be read as an avatar ({exc})"))

        t = threading.Thread(target=work, name="avatar-load", daemon=True)
        self._loading[spec] = (t, box)
        t.start()

    def _sync_avatar(self) -> None:
        s = self.settings
        for spec, (t, box) in list(self._loading.items()):
            if t.is_alive():
                continue
            del self._loading[spec]
            res = box[0] if box else InputError(f"{spec}: not loaded")
            if isinstance(res, Exception):
                self._refuse(spec, str(res))
            else:
                self._add_mesh(spec, *res)
                if s.avatar == spec:
                    self._show_avatar(spec)
        if s.avatar != self.avatar_spec:
            self.set_avatar(s.avatar)
        for spec in s.dancer_avatars:
            if spec and spec != CAPSULES and avatar_key(spec) not in self._meshes:
                self._request(spec)
        if not self._loading:
            self._prune()

    def _refuse(self, spec: str, why: str) -> None:
        s = self.settings
        if s.avatar == spec:
            self.avatar_error = why
            log.warning("avatar %s refused, keeping %s: %s", spec, self.avatar_spec, why)
            s.avatar = self.avatar_spec
        if spec in s.dancer_avatars:
            who = ", ".join(str(k + 1) for k, a in enumerate(s.dancer_avatars) if a == spec)
            log.warning("avatar %s refused, dancer %s dances the show's: %s", spec, who, why)
            s.dancer_avatars = ["" if a == spec else a for a in s.dancer_avatars]

    def _add_mesh(self, spec: str, avatar: Avatar, far: Avatar) -> None:
        key = avatar_key(spec)
        if key in self._meshes:
            return
        self._meshes[key] = _Mesh(avatar, self._upload(avatar), self._upload(far))

    def _upload(self, avatar: Avatar) -> _Gpu:
        shade = avatar.shade / max(float(avatar.shade.max()), 1e-6)
        data = np.concatenate(
            [avatar.vertices, avatar.normals, avatar.joints, avatar.weights, shade[:, None]],
            axis=1,
        ).astype(np.float32)
        return _Gpu(
            self.ctx.buffer(data.tobytes()),
            self.ctx.buffer(avatar.indices.astype("u4").tobytes()),
            avatar.triangles,
            avatar.closed,
        )

    def _show_avatar(self, spec: str) -> None:
        self.avatar_spec, self.avatar_error = spec, None
        self.settings.avatar = spec
        self._prune()

    def _prune(self) -> None:
        """Release the meshes no dancer dances any more."""
        s = self.settings
        keep = {avatar_key(a) for a in (self.avatar_spec, s.avatar, *s.dancer_avatars) if a}
        for key in [k for k in self._meshes if k not in keep]:
            self._meshes.pop(key).release()

    def dancer_avatar(self, k: int) -> str:
        """The avatar dancer k (0-based) dances now: its own once read, else the show's."""
        own = self.settings.dancer_avatars
        spec = own[k] if k < len(own) else ""
        if spec and (spec == CAPSULES or avatar_key(spec) in self._meshes):
            return spec
        return self.avatar_spec

    def avatar_bones(self, frame: StageFrame, p: np.ndarray) -> np.ndarray:
        """(B, 4, 4) the show's avatar's bone matrices for `frame` (row-major)."""
        assert self.avatar is not None
        return bone_matrices(self.avatar, p, frame.quats)

    def _warp_bytes(self) -> bytes:
        if self._warp_for != self.keystone.corners:
            self._warp_for = list(self.keystone.corners)
            self._warp = warp_matrix(self.keystone.corners).T.astype("f4").tobytes()
        return self._warp

    def _vao(self, name: str):
        prog = self.shaders.get("decal" if name == "ring" else name)
        cached = self._vaos.get(name)
        if cached is not None and cached[0] is prog:
            return prog, cached[1]
        ctx = self.ctx
        if name == "body":
            vao = ctx.vertex_array(
                prog,
                [
                    (self._mesh_vbo, "3f 3f", "in_pos", "in_normal"),
                    (self._seg_vbo, "3f 3f 2f/i", "in_a", "in_b", "in_r"),
                ],
                index_buffer=self._mesh_ibo,
            )
        elif name == "floor":
            vao = ctx.vertex_array(prog, [(self._square_vbo, "2f", "in_xz")])
        elif name in ("decal", "ring"):
            vbo = self._decal_vbo if name == "decal" else self._ring_vbo
            vao = ctx.vertex_array(
                prog, [(self._square_vbo, "2f", "in_corner"), (vbo, "4f/i", "in_decal")]
            )
        elif name == "trail":
            vao = ctx.vertex_array(prog, [(self._trail_vbo, "3f 1f", "in_pos", "in_alpha")])
        elif name == "upscale":
            vao = ctx.vertex_array(prog, [(self._quad_vbo, "2f", "in_corner")])
        elif name == "hud":
            vao = ctx.vertex_array(
                prog,
                [
                    (self._quad_vbo, "2f", "in_corner"),
                    (self._hud_vbo, "2f 1f/i", "in_cell", "in_glyph"),
                ],
            )
        else:
            raise KeyError(name)
        self._vaos[name] = (prog, vao)
        return prog, vao

    def _mesh_vao(self, mesh: _Gpu):
        """The avatar program and `mesh`'s vertex array for it."""
        prog = self.shaders.get("avatar")
        if mesh.prog is not prog:
            if mesh.vao is not None:
                mesh.vao.release()
            mesh.vao = self.ctx.vertex_array(
                prog,
                [
                    (
                        mesh.vbo,
                        "3f 3f 4f 4f 1f",
                        "in_pos",
                        "in_normal",
                        "in_joints",
                        "in_weights",
                        "in_shade",
                    )
                ],
                index_buffer=mesh.ibo,
                index_element_size=4,
            )
            mesh.prog = prog
        return prog, mesh.vao

    # -- drawing --
    def _update_accent(self, frame: StageFrame, dt: float) -> None:
        if not self.settings.beat_accents:
            self._accent, self._ring = 0.0, -1.0
            return
        if frame.beat_phase < self._last_phase - 0.5:  # the phase wrapped: a beat
            self._accent = 1.0
            self._ring = 0.0
        self._last_phase = frame.beat_phase
        self._accent *= math.exp(-ACCENT_DECAY * dt)
        if self._ring >= 0.0:
            self._ring += dt * 1.5
            if self._ring > 1.0:
                self._ring = -1.0

    def _update_trails(self, ps: list[np.ndarray]) -> int:
        """Add this frame's hands and feet of every dancer (`ps`: each (24, 3)) to the
        trails; returns how many frames long they are now."""
        n = self.settings.trail_length
        if n <= 1:
            self._trail_n = 0
            return 0
        if len(ps) != self._trail_dancers:  # another crew: its trails start here
            self._trail_dancers, self._trail_n = len(ps), 0
        n = min(n, self._trail_cap)
        self._trail_hist = np.roll(self._trail_hist, 1, axis=0)
        k = len(body.TRAIL_JOINTS)
        for i, p in enumerate(ps):
            self._trail_hist[0, i * k : (i + 1) * k] = p[body.TRAIL_JOINTS]
        self._trail_n = min(self._trail_n + 1, n)
        return self._trail_n

    def _trail_ribbons(self, eye: np.ndarray, n: int) -> int:
        m = self._trail_dancers * len(body.TRAIL_JOINTS)
        pts = self._trail_hist[:n, :m].transpose(1, 0, 2)  # (joints, n, 3)
        tang = np.gradient(pts, axis=1)
        view = eye[None, None, :].astype(np.float32) - pts
        side = np.cross(tang, view)
        norm = np.linalg.norm(side, axis=-1, keepdims=True)
        side = side / np.maximum(norm, 1e-6)
        age = np.linspace(1.0, 0.0, n, dtype=np.float32)
        width = (0.035 * age)[None, :, None]
        verts = np.empty((pts.shape[0], n, 2, 4), np.float32)
        verts[:, :, 0, :3] = pts + side * width
        verts[:, :, 1, :3] = pts - side * width
        verts[:, :, :, 3] = (age**1.5 * 0.8)[None, :, None]
        self._trail_vbo.write(verts.tobytes())
        return n * 2

    def draw_scaled(
        self,
        frame: StageFrame,
        target,
        size: tuple[int, int],
        scale: float,
        dt: float | None = None,
        finish=None,
    ) -> None:
        """Render `frame` at `scale` x `size` pixels and stretch it over `target` (`size`
        pixels, e.g. the window): the frame budget's dynamic resolution. The HUD is drawn
        at full resolution after the stretch, so its text stays sharp. `finish` (a
        glFinish that releases the interpreter lock, as a ctypes call does) completes the
        small picture before the stretch samples it: otherwise the stretch's draw call
        waits for the rasteriser while holding the lock, and the engine's threads wait."""
        size = (int(size[0]), int(size[1]))
        if scale >= 1.0:
            self.resize(size)
            self.draw(frame, target, dt)
            return
        ctx, mgl = self.ctx, self._mgl
        low = max(1, round(size[0] * scale)), max(1, round(size[1] * scale))
        if self._low is None or self._low[0] != low:
            self._release_low()
            tex = ctx.texture(low, 4)
            # Bilinear on a GPU; on a CPU rasteriser nearest, which costs a third less
            # at 1080p (measured 15 -> 11 ms for the stretch).
            f = mgl.NEAREST if is_software(ctx) else mgl.LINEAR
            tex.filter = (f, f)
            depth = ctx.depth_renderbuffer(low)
            self._low = (
                low,
                tex,
                depth,
                ctx.framebuffer(color_attachments=[tex], depth_attachment=depth),
            )
        assert self._low is not None
        _, tex, _, fbo = self._low
        self.resize(low)
        self.draw(frame, fbo, dt, hud=False)
        if finish is not None:
            finish()
        target.use()
        tex.use(0)
        prog, vao = self._vao("upscale")
        _set(prog, "u_image", 0)
        vao.render(mgl.TRIANGLE_STRIP)
        if self.settings.hud and not self.settings.blackout:
            self._draw_hud(frame, target, size)

    def _release_low(self) -> None:
        if self._low is not None:
            for obj in self._low[1:]:
                obj.release()
            self._low = None

    def draw(
        self,
        frame: StageFrame,
        target,
        dt: float | None = None,
        hud: bool = True,
    ) -> None:
        """Render `frame` into `target` (a moderngl Framebuffer the size of the renderer)."""
        ctx, mgl, s = self.ctx, self._mgl, self.settings
        now = time.perf_counter()
        if dt is None:
            dt = 0.0 if self._last_t is None else min(now - self._last_t, 0.25)
        self._last_t = now
        col = theme(s.theme)
        ps, qs = [], []
        for pos, q in frame.bodies:
            p = np.asarray(pos, np.float32)
            if not np.all(np.isfinite(p)):
                p = np.nan_to_num(p, nan=0.0, posinf=0.0, neginf=0.0)
            ps.append(p)
            qs.append(q)
        n = len(ps)
        p = ps[0]
        self._update_accent(frame, dt)
        n_trail = self._update_trails(ps)
        self._sync_avatar()
        if s.blackout:
            target.use()
            target.clear(0.0, 0.0, 0.0, 1.0)
            return
        self.rig.preset, self.rig.orbit = s.camera, s.orbit
        w, h = self.size
        pelvises = np.array([x[0] for x in ps]) if n > 1 else None
        view = self.rig.update(p[0], frame.time, dt, crew=pelvises, aspect=w / h)
        vp, eye = view_proj(view, self.rig.target, w / h)
        self.last_view_proj, self.last_eye = vp, eye  # for tests and picking
        vp_bytes = vp.T.astype("f4").tobytes()
        accent = self._accent

        fbo = self._msaa if self._msaa is not None else target
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
        ctx.enable(mgl.DEPTH_TEST)
        warp = self._warp_bytes()
        dimmer = float(max(0.0, min(1.0, s.dimmer)))
        for i in range(4):
            ctx.enable_direct(GL_CLIP_DISTANCE0 + i)
        ctx.disable(mgl.BLEND)
        # floor, with a faint glow under each dancer
        prog, vao = self._vao("floor")
        _stage_uniforms(prog, vp_bytes, warp, dimmer)
        centre = self.rig.target[[0, 2]]
        _set(prog, "u_centre", (float(centre[0]), float(centre[1])))
        _set(prog, "u_extent", 9.0 + self.rig.fit)
        _set(prog, "u_grid", col["grid"])
        roots = self._roots
        for i, x in enumerate(ps):
            roots[i] = x[0, 0], x[0, 2]
        _write(prog, "u_roots", roots.tobytes())
        _set(prog, "u_n_roots", n)
        vao.render(mgl.TRIANGLE_STRIP)
        # decals: contact shadows (darken), then the beat rings (add); no depth test, they
        # lie on the floor and the bodies drawn next cover them
        ctx.disable(mgl.DEPTH_TEST)
        ctx.enable(mgl.BLEND)
        prog, vao = self._vao("decal")
        _stage_uniforms(prog, vp_bytes, warp, dimmer)
        _set(prog, "u_rim", col["rim"])
        k = len(body.SHADOW_JOINTS)
        dec = self._decals[: n * k]
        for i, x in enumerate(ps):
            sj = x[body.SHADOW_JOINTS]
            height = np.maximum(sj[:, 1], 0.0)
            d = dec[i * k : (i + 1) * k]
            d[:, 0], d[:, 1] = sj[:, 0], sj[:, 2]
            d[:, 2] = body.SHADOW_RADII * (1.0 + 2.0 * height)
            d[:, 3] = 0.85 / (1.0 + 4.0 * height)
        self._decal_vbo.write(dec.tobytes())
        ctx.blend_func = mgl.ZERO, mgl.ONE_MINUS_SRC_ALPHA
        _set(prog, "u_mode", 0)
        vao.render(mgl.TRIANGLE_STRIP, instances=len(dec))
        if self._ring >= 0.0:
            prog, vao = self._vao("ring")
            _stage_uniforms(prog, vp_bytes, warp, dimmer)
            _set(prog, "u_rim", col["rim"])
            rings = self._rings[:n]
            for i, x in enumerate(ps):
                rings[i] = x[0, 0], x[0, 2], 0.5 + 2.7 * self._ring, 0.8 * (1.0 - self._ring)
            self._ring_vbo.write(rings.tobytes())
            ctx.blend_func = mgl.ONE, mgl.ONE
            _set(prog, "u_mode", 1)
            _set(prog, "u_ring_width", 0.04)
            vao.render(mgl.TRIANGLE_STRIP, instances=n)
        ctx.disable(mgl.BLEND)
        ctx.enable(mgl.DEPTH_TEST)
        # bodies: each dancer's avatar (one draw each, the mesh shared by all who dance
        # it), the capsule dancers in one instanced draw
        if self.samples <= 1:  # silhouette anti-aliasing by blending the edge pixels
            ctx.enable(mgl.BLEND)
            ctx.blend_func = mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA
        lit = (vp_bytes, warp, dimmer, eye, col, accent)
        capsules: list[np.ndarray] = []
        lit_prog = None
        meshes = [self._meshes.get(avatar_key(self.dancer_avatar(i))) for i in range(n)]
        if n > 1:  # a crew: everyone's joint matrices at once, the small ones drawn far
            joints = self._crew_joints(ps, qs)
            far = self._far(ps, view, eye, h)
        for i, x in enumerate(ps):
            mesh = meshes[i]
            if mesh is None:
                capsules.append(x)
                continue
            gpu = mesh.far if n > 1 and far[i] else mesh.near
            prog, vao = self._mesh_vao(gpu)
            if prog is not lit_prog:  # one program for every avatar: its uniforms once
                self._body_uniforms(prog, *lit)
                lit_prog = prog
            if n > 1:
                bones = joints[i][mesh.avatar.bone_joint]
            else:
                bones = bone_matrices(mesh.avatar, x, qs[i])
            self._bones[: len(bones)] = bones.transpose(0, 2, 1)  # GLSL: column-major
            _write(prog, "u_bones", self._bones.tobytes())
            if gpu.cull:
                ctx.enable(mgl.CULL_FACE)  # glTF: counter-clockwise front faces
            if self._unlocked.ok:
                self._unlocked(prog, vao, 3 * gpu.triangles)
            else:
                vao.render(mgl.TRIANGLES)
            ctx.disable(mgl.CULL_FACE)
        if capsules:
            prog, vao = self._vao("body")
            self._body_uniforms(prog, *lit)
            ns = body.N_SEGMENTS
            for i, x in enumerate(capsules):
                body.segments(x, self._seg[i * ns : (i + 1) * ns])
            self._seg_vbo.write(self._seg[: len(capsules) * ns].tobytes())
            vao.render(mgl.TRIANGLES, instances=len(capsules) * ns)
        ctx.disable(mgl.BLEND)
        # trails (additive, after the opaque scene)
        if n_trail > 1:
            nv = self._trail_ribbons(eye, n_trail)
            prog, vao = self._vao("trail")
            _stage_uniforms(prog, vp_bytes, warp, dimmer)
            _set(prog, "u_rim", col["rim"])
            ctx.enable(mgl.BLEND)
            ctx.blend_func = mgl.ONE, mgl.ONE
            ctx.depth_mask = False
            for j in range(self._trail_dancers * len(body.TRAIL_JOINTS)):
                vao.render(mgl.TRIANGLE_STRIP, vertices=nv, first=j * nv)
            ctx.depth_mask = True
            ctx.disable(mgl.BLEND)
        ctx.disable(mgl.DEPTH_TEST)
        for i in range(4):
            ctx.disable_direct(GL_CLIP_DISTANCE0 + i)
        if fbo is not target:  # resolve the MSAA buffer into the output
            ctx.copy_framebuffer(target, fbo)
            target.use()
        if s.hud and hud:
            self._draw_hud(frame, target, self.size)

    @staticmethod
    def _crew_joints(ps: list[np.ndarray], qs: list) -> list[np.ndarray]:
        """Each dancer's joint matrices (24, 4, 4): those posed by rotations in one go."""
        ok = [
            i
            for i, q in enumerate(qs)
            if q is not None and np.shape(q) == (24, 4) and np.all(np.isfinite(q))
        ]
        out: list[np.ndarray] = [np.empty(0)] * len(ps)
        if ok:
            world = world_rotations_many(np.stack([qs[i] for i in ok]))
            mats = joint_matrices_many(np.stack([ps[i] for i in ok]), world)
            for k, i in enumerate(ok):
                out[i] = mats[k]
        for i in set(range(len(ps))) - set(ok):
            out[i] = joint_matrices(ps[i], world_rotations_from_positions(ps[i]))
        return out

    @staticmethod
    def _far(ps: list[np.ndarray], view, eye: np.ndarray, height: int) -> list[bool]:
        """Which dancers stand small on screen (under FAR_PIXELS tall): the far mesh."""
        forward = -np.array(
            [
                math.cos(view.elevation) * math.sin(view.azimuth),
                math.sin(view.elevation),
                math.cos(view.elevation) * math.cos(view.azimuth),
            ]
        )
        focal = height / 2 / math.tan(math.radians(view.fov) / 2)  # pixels
        depth = (np.array([x[0] for x in ps], float) - eye) @ forward
        return list(FIGURE_HEIGHT * focal < FAR_PIXELS * np.maximum(depth, 1e-3))

    def _body_uniforms(self, prog, vp_bytes, warp, dimmer, eye, col, accent) -> None:
        """What the body programs (capsules, avatar) take besides the pose."""
        _stage_uniforms(prog, vp_bytes, warp, dimmer)
        _set(prog, "u_eye", tuple(float(x) for x in eye))
        _set(prog, "u_body", col["body"])
        _set(prog, "u_rim", col["rim"])
        _set(prog, "u_accent", float(accent))
        _set(prog, "u_edge_aa", 0.0 if self.samples > 1 else 1.0)

    # -- HUD --
    def _load_font(self):
        import importlib.util
        import json

        from PIL import Image

        # Locate moderngl-window's bundled font without importing the package (slow).
        spec = importlib.util.find_spec("moderngl_window")
        base = (
            Path(next(iter(spec.submodule_search_locations))) / "text" / "bitmapped" / "bitmapped"
        )
        meta = json.loads((base / "text" / "meta.json").read_text())
        img = np.asarray(Image.open(base / "textures" / "VeraMono.png").convert("RGBA"))
        cw, ch, n = meta["character_width"], meta["character_height"], meta["characters"]
        alpha = np.ascontiguousarray(img[:, :, 3] if img[:, :, 3].min() < 255 else img[:, :, 0])
        tex = self.ctx.texture_array((cw, ch, n), 1, alpha.tobytes())
        tex.build_mipmaps()
        table = {}
        k = 0
        for r in meta["character_ranges"]:
            for code in range(r["min"], r["max"] + 1):
                table[chr(code)] = k
                k += 1
        self._font = (tex, table, cw / ch)

    def _draw_hud(self, frame: StageFrame, target, size: tuple[int, int]) -> None:
        if self._font is None:
            self._load_font()
        assert self._font is not None
        tex, table, aspect = self._font
        text = hud_text(frame)
        cells = np.array([(i, 0, table.get(c, table[" "])) for i, c in enumerate(text)], "f4")
        self._hud_vbo.write(cells.tobytes())
        prog, vao = self._vao("hud")
        h = max(14.0, size[1] / 40)
        _set(prog, "u_origin", (h * 0.6, h * 0.5))
        _set(prog, "u_char", (h * aspect, h))
        _set(prog, "u_screen", (float(size[0]), float(size[1])))
        _set(prog, "u_color", (0.9, 0.9, 0.9))
        tex.use(1)
        _set(prog, "u_font", 1)
        self.ctx.enable(self._mgl.BLEND)
        self.ctx.blend_func = self._mgl.SRC_ALPHA, self._mgl.ONE_MINUS_SRC_ALPHA
        vao.render(self._mgl.TRIANGLE_STRIP, instances=len(cells))
        self.ctx.disable(self._mgl.BLEND)

    def release(self) -> None:
        self._release_low()
        for mesh in self._meshes.values():
            mesh.release()
        self._meshes.clear()
        for _, vao in self._vaos.values():
            vao.release()
        self._vaos.clear()
