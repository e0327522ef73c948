"""`livedance eval`: metrics over folders of motion files, with music beats from a music
folder (NAME.beats.json from `livedance beats --out`, else the tracker over NAME.wav...)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from livedance.audio.filesource import read_audio
from livedance.errors import InputError
from livedance.eval.metrics import evaluate, smoothness_vs_real
from livedance.features.extractor import track_audio
from livedance.motion.files import MOTION_INPUTS, load_motion
from livedance.train.data import AUDIO_EXTS

FPS = 60.0


def _motions(folder: Path) -> dict[str, np.ndarray]:
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MOTION_INPUTS)
    if not files:
        raise InputError(f"{folder}: holds no motion files ({', '.join(MOTION_INPUTS)})")
    return {p.stem: load_motion(p, fps=FPS).joints() for p in files}


def music_beat_frames(music: Path, stem: str) -> np.ndarray | None:
    beats_file = music / f"{stem}.beats.json"
    if beats_file.exists():
        return np.asarray(json.loads(beats_file.read_text())["beats"]) * FPS

    for ext in AUDIO_EXTS:
        f = music / f"{stem}{ext}"
        if f.exists():
            return np.asarray(track_audio(read_audio(f)).beats) * FPS
    return None


def run_eval(generated: str | Path, real: str | Path, music: str | Path | None = None) -> dict:
    gen = _motions(Path(generated))
    ref = _motions(Path(real))
    beats = None
    if music is not None:
        beats = [music_beat_frames(Path(music), s) for s in gen]
        if all(b is None for b in beats):
            raise InputError(
                f"{music}: no music or NAME.beats.json matches the generated "
                f"files ({', '.join(list(gen)[:3])}...)"
            )
    res = evaluate(list(gen.values()), list(ref.values()), FPS, beats)
    # What the audience sees first: pops per second, and speed, acceleration and jerk as
    # ratios to the real set's (give a real set of the generated dance's style).
    res["smoothness"] = smoothness_vs_real(list(gen.values()), list(ref.values()), FPS)
    return res
