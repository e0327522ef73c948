"""Cameras: the presets (front, three-quarter, orbit, top), smooth transitions between them,
a target that follows the dancer, and the view/projection matrices (numpy, row-major)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PRESETS = ("front", "three_quarter", "orbit", "top")
TARGET_HEIGHT = 0.9  # metres: look at the dancer's middle
ORBIT_SPEED = 0.25  # rad/s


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


def view_proj(view: View, target: np.ndarray, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """(view-projection matrix, eye position) for a camera looking at `target`."""
    eye = eye_position(view, target)
    return perspective(view.fov, aspect) @ look_at(eye, target), eye


class CameraRig:
    """The live camera: eases toward the chosen preset (time constant `ease_s`) and follows
    the dancer's root on the floor, more slowly, so steps do not shake the picture."""

    def __init__(self, preset: str = "front", ease_s: float = 0.6, follow_s: float = 1.2):
        self.preset = preset
        preset_view(preset)  # validates the name
        self.ease_s, self.follow_s = ease_s, follow_s
        self.orbit = 0.0  # extra azimuth (radians), e.g. from a MIDI knob
        self._view = np.array(self._params(preset_view(preset)))
        self._target: np.ndarray | None = None

    @staticmethod
    def _params(v: View) -> tuple[float, float, float, float]:
        return (v.azimuth, v.elevation, v.distance, v.fov)

    def set_preset(self, name: str) -> None:
        preset_view(name)
        self.preset = name

    def update(self, root: np.ndarray, t: float, dt: float) -> View:
        want = np.array(self._params(preset_view(self.preset, t, self.orbit)))
        # Ease along the shorter way round for the azimuth.
        want[0] = self._view[0] + (want[0] - self._view[0] + math.pi) % (2 * math.pi) - math.pi
        a = 1.0 - math.exp(-dt / self.ease_s) if dt > 0 else 1.0
        self._view += (want - self._view) * a
        floor = np.array([root[0], TARGET_HEIGHT, root[2]], float)
        if self._target is None or not np.all(np.isfinite(self._target)):
            self._target = floor
        else:
            b = 1.0 - math.exp(-dt / self.follow_s) if dt > 0 else 1.0
            self._target += (floor - self._target) * b
        return View(*self._view)

    @property
    def target(self) -> np.ndarray:
        return self._target if self._target is not None else np.array([0, TARGET_HEIGHT, 0.0])
