"""Cameras: the presets (front, three-quarter, orbit, top), smooth transitions between them,
a target that follows the dancer (a crew: the middle of the dancers, with the camera backed
off until all of them are in the frame), and the view/projection matrices (numpy,
row-major)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PRESETS = ("front", "three_quarter", "orbit", "top")
TARGET_HEIGHT = 0.9  # metres: look at the dancer's middle
ORBIT_SPEED = 0.25  # rad/s
# A crew's framing: each pelvis with this much room about it (arms, a step) and the
# floor to this height (a raised arm, a jump) must be in the frame.
CREW_MARGIN = 1.0  # m
CREW_HEIGHT = 2.1  # m
FIT_OUT_S = 0.35  # s: backing off to take in the crew (about a second to settle)
FIT_IN_S = 1.0  # s: closing in again, slower, so a dancer's sway does not pump the picture


@dataclass(frozen=True)
class View:
    azimuth: float  # radians, 0 = in front of the dancer (+z), positive toward +x
    elevation: float  # radians above the horizon
    distance: float  # metres from the target
    fov: float = 40.0  # vertical field of view, degrees


def preset_view(name: str, t: float = 0.0, orbit: float = 0.0) -> View:
    if name == "front":
        return View(0.0 + orbit, 0.12, 4.2)
    if name == "three_quarter":
        return View(math.radians(40) + orbit, 0.3, 4.4)
    if name == "orbit":
        return View(t * ORBIT_SPEED + orbit, 0.22, 4.6)
    if name == "top":
        return View(orbit, math.radians(80), 5.5)
    raise ValueError(f"camera {name!r}: not one of {', '.join(PRESETS)}")


def perspective(
    fov_deg: float, aspect: float, near: float = 0.05, far: float = 100.0
) -> np.ndarray:
    f = 1.0 / math.tan(math.radians(fov_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-6:  # looking straight down: pick any horizontal right
        s = np.array([1.0, 0.0, 0.0])
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def eye_position(view: View, target: np.ndarray) -> np.ndarray:
    ce = math.cos(view.elevation)
    return np.asarray(target, float) + view.distance * np.array(
        [ce * math.sin(view.azimuth), math.sin(view.elevation), ce * math.cos(view.azimuth)]
    )


def fit_distance(view: View, target: np.ndarray, points: np.ndarray, aspect: float) -> float:
    """The least distance from `target` at which a camera in `view`'s direction (azimuth,
    elevation, field of view) sees every one of `points` (M, 3), at this aspect ratio."""
    back = eye_position(View(view.azimuth, view.elevation, 1.0), np.zeros(3))  # to the eye
    right = np.cross(-back, (0.0, 1.0, 0.0))
    n = float(np.linalg.norm(right))
    right = right / n if n > 1e-6 else np.array([1.0, 0.0, 0.0])
    up = np.cross(right, -back)
    r = np.asarray(points, float) - np.asarray(target, float)
    along = r @ back  # how far toward the eye a point lies
    tv = math.tan(math.radians(view.fov) / 2)
    th = tv * aspect
    # A point at depth z = d - along from the eye is in the frame when |x| <= th z and
    # |y| <= tv z.
    need = np.maximum(along + np.abs(r @ right) / th, along + np.abs(r @ up) / tv)
    return float(need.max()) if len(need) else 0.0


def crew_points(pelvises: np.ndarray, view: View) -> np.ndarray:
    """(8 N, 3) what of a crew must be in the frame: about each pelvis (N, 3), CREW_MARGIN
    to the camera's left and right, toward it and away, at the floor and at CREW_HEIGHT."""
    back = eye_position(View(view.azimuth, 0.0, 1.0), np.zeros(3))  # horizontal, to the eye
    right = np.array([back[2], 0.0, -back[0]])
    offs = np.array([right, -right, back, -back]) * CREW_MARGIN
    base = np.asarray(pelvises, float).copy()
    base[:, 1] = 0.0
    pts = base[:, None, None, :] + offs[None, :, None, :]
    pts = np.repeat(pts, 2, axis=2)
    pts[:, :, 1, 1] = CREW_HEIGHT
    return pts.reshape(-1, 3)


def view_proj(view: View, target: np.ndarray, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """(view-projection matrix, eye position) for a camera looking at `target`."""
    eye = eye_position(view, target)
    return perspective(view.fov, aspect) @ look_at(eye, target), eye


class CameraRig:
    """The live camera: eases toward the chosen preset (time constant `ease_s`) and follows
    the dancer's root on the floor, more slowly, so steps do not shake the picture. Given a
    crew's pelvises it follows their middle instead and backs off from the preset's
    distance as far as it takes to frame them all (crew_points), easing out within about a
    second and back in more slowly; a solo show is framed by the preset alone."""

    def __init__(self, preset: str = "front", ease_s: float = 0.6, follow_s: float = 1.2):
        self.preset = preset
        preset_view(preset)  # validates the name
        self.ease_s, self.follow_s = ease_s, follow_s
        self.orbit = 0.0  # extra azimuth (radians), e.g. from a MIDI knob
        self._view = np.array(self._params(preset_view(preset)))
        self._target: np.ndarray | None = None
        self.fit = 0.0  # m: how much further back than the preset a crew needs it

    @staticmethod
    def _params(v: View) -> tuple[float, float, float, float]:
        return (v.azimuth, v.elevation, v.distance, v.fov)

    def set_preset(self, name: str) -> None:
        preset_view(name)
        self.preset = name

    def update(
        self,
        root: np.ndarray,
        t: float,
        dt: float,
        crew: np.ndarray | None = None,
        aspect: float = 16 / 9,
    ) -> View:
        """The view for this frame. `root`: the dancer's pelvis; `crew`: every dancer's
        pelvis (N, 3) when there are several (then their middle is followed and all of
        them are framed at `aspect`)."""
        several = crew is not None and len(crew) > 1
        if several:
            pel = np.asarray(crew, float)
            ok = np.all(np.isfinite(pel), axis=1)
            several = int(ok.sum()) > 1
            if several:
                pel = pel[ok]
                lo, hi = pel.min(axis=0), pel.max(axis=0)
                root = (lo + hi) / 2
        want = np.array(self._params(preset_view(self.preset, t, self.orbit)))
        # Ease along the shorter way round for the azimuth.
        want[0] = self._view[0] + (want[0] - self._view[0] + math.pi) % (2 * math.pi) - math.pi
        a = 1.0 - math.exp(-dt / self.ease_s) if dt > 0 else 1.0
        self._view += (want - self._view) * a
        floor = np.array([root[0], TARGET_HEIGHT, root[2]], float)
        first = self._target is None
        if self._target is None or not np.all(np.isfinite(self._target)):
            self._target = floor
        else:
            b = 1.0 - math.exp(-dt / self.follow_s) if dt > 0 else 1.0
            self._target += (floor - self._target) * b
        view = View(*self._view)
        want_fit = 0.0
        if several:
            need = fit_distance(view, self._target, crew_points(pel, view), aspect)
            want_fit = max(0.0, need - view.distance)
        if want_fit != self.fit:
            tau = FIT_OUT_S if want_fit > self.fit else FIT_IN_S
            c = 1.0 - math.exp(-dt / tau) if dt > 0 and not first else 1.0
            self.fit += (want_fit - self.fit) * c
            if want_fit == 0.0 and self.fit < 1e-4:
                self.fit = 0.0  # back to the solo framing exactly
        if self.fit == 0.0:
            return view
        return View(view.azimuth, view.elevation, view.distance + self.fit, view.fov)

    @property
    def target(self) -> np.ndarray:
        return self._target if self._target is not None else np.array([0, TARGET_HEIGHT, 0.0])
