"""Make the README's stage snapshots: one real CMU pose (subject 05, modern dance, from
the committed test data) drawn as the capsules and as each shipped mannequin, in two
themes, offscreen through EGL. Run from the repository root:

    python docs/snapshots/make.py

Writes docs/snapshots/avatars-<theme>.png (three tiles: capsules, mannequin,
mannequin-female)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from livedance.motion.files import load_motion
from livedance.motion.rotations import matrix_to_quaternion
from livedance.render.offscreen import render_motion_frames
from livedance.render.stage import StageSettings

ROOT = Path(__file__).resolve().parents[2]
MOTION = ROOT / "tests" / "data" / "shared" / "motion" / "cmu_subject05" / "05_02.bvh"
FRAME = 230  # at 60 FPS: a reach with the arms apart
LOOKS = ("capsules", "mannequin", "mannequin-female")
THEMES = ("neon", "fire")
TILE = (400, 300)


def main() -> None:
    motion = load_motion(MOTION)
    joints = motion.joints().astype(np.float32)[FRAME : FRAME + 1]
    quats = matrix_to_quaternion(motion.rotations).astype(np.float32)[FRAME : FRAME + 1]
    for th in THEMES:
        sheet = Image.new("RGB", (TILE[0] * len(LOOKS), TILE[1]))
        for n, look in enumerate(LOOKS):
            settings = StageSettings(theme=th, camera="three_quarter", avatar=look)
            for _, img in render_motion_frames(joints, 60.0, (800, 600), settings, quats=quats):
                tile = Image.fromarray(img).resize(TILE, Image.LANCZOS)
            ImageDraw.Draw(tile).text((10, 8), look, fill=(230, 230, 230))
            sheet.paste(tile, (n * TILE[0], 0))
        out = Path(__file__).parent / f"avatars-{th}.png"
        sheet.save(out, optimize=True)
        print(out, f"{out.stat().st_size // 1024} KB")


if __name__ == "__main__":
    main()
