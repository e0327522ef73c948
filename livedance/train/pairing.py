"""Paired dance and music from unpaired data: time-warp real dance so that its kinematic
beats land on the music's beats.

1. Kinematic beats of the motion: local minima of smoothed mean joint speed (the
   BeatAlign definition, `livedance.eval.metrics.motion_beats`).
2. Matching: a dynamic programme over (music beat, motion beat) pairs finds the longest
   chain in which each motion beat interval spans one or two music beat intervals (or a
   motion beat is skipped), with the local playback rate within [MIN_RATE, MAX_RATE]
   and as close to 1 as possible.
3. Warp: a monotone cubic (PCHIP) through the matched (music time, motion time) anchors
   gives a smooth warp; the motion is resampled (slerp) at the warped times at 60 FPS.

4. Energy (optional, `calm` < 1): captures danced without music do not get calmer when
   the music does, so nothing teaches a model to. Where the music is quiet (its causal
   1-s loudness below the track's loud parts: a breakdown, an intro), the upper body's
   rotations are drawn toward their 1.5-s moving average, down to `calm` of their
   movement at 13 dB below; the legs keep stepping (feet stay planted, no skating). The
   model hears loudness in its features and learns to dance smaller and slower there.

The result is a folder `livedance train` reads: NAME.npz (motion) + NAME.wav (music, with
`MUSIC_LEAD_S` of music before the motion starts, recorded as `music_offset_s` in the
npz so the causal music window has history) and splits/val.txt.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from livedance.audio.demo import GENRES, DemoTrack
from livedance.audio.filesource import read_audio
from livedance.features.extractor import track_audio
from livedance.motion.kinematic import beat_align, motion_beats
from livedance.motion.motion import SmplMotion
from livedance.motion.npzfile import save_npz
from livedance.motion.rotations import (
    matrix_to_quaternion,
    project_to_so3,
    quaternion_to_matrix,
    slerp,
)
from livedance.progress import say

log = logging.getLogger(__name__)

MIN_RATE, MAX_RATE = 0.8, 1.25
MUSIC_LEAD_S = 4.0
FPS = 60
# SMPL joints of the upper body (spine up, arms, head) that energy following calms.
UPPER_BODY = (3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23)
QUIET_DB = 13.0  # this far below the track's loud parts: the calmest


def loudness_db(audio: np.ndarray, sr: int = 48000, fps: int = FPS) -> np.ndarray:
    """Causal 1-s loudness (dB) per frame relative to the track's loud parts (its 95th
    percentile): ~0 in the full arrangement, about -13 in a drumless breakdown."""
    hop = sr // fps
    n = len(audio) // hop
    ms = (np.asarray(audio[: n * hop], np.float64).reshape(n, hop) ** 2).mean(axis=1)
    env = np.convolve(ms, np.ones(fps) / fps)[:n]
    db = 10 * np.log10(env + 1e-10)
    return db - np.percentile(db, 95)


def follow_energy(motion: SmplMotion, rel_db: np.ndarray, calm: float) -> SmplMotion:
    """Calm the upper body where the music is quiet (see the module docstring).
    `rel_db` is per motion frame; `calm` the amplitude left at QUIET_DB below."""
    from scipy.ndimage import uniform_filter1d

    if calm >= 1.0:
        return motion
    n = len(motion)
    r = np.clip((np.asarray(rel_db[:n]) + QUIET_DB) / (QUIET_DB - 2.0), 0.0, 1.0)
    r = uniform_filter1d(np.pad(r, (0, n - len(r)), mode="edge"), 30, mode="nearest")
    amp = calm + (1.0 - calm) * r
    rots = motion.rotations.copy()
    up = list(UPPER_BODY)
    mean = project_to_so3(uniform_filter1d(rots[:, up], 90, axis=0, mode="nearest"))
    q = slerp(matrix_to_quaternion(mean), matrix_to_quaternion(rots[:, up]), amp[:, None])
    rots[:, up] = quaternion_to_matrix(q)
    return SmplMotion(rots, motion.trans.copy(), motion.fps)


@dataclass
class Warp:
    music_start: float  # seconds in the music where the warped motion starts
    motion: SmplMotion  # warped, at FPS, frame 0 = music_start
    anchors: int  # matched beats
    rates: tuple[float, float]  # min, max local playback rate


def match_beats(motion_t: np.ndarray, music_t: np.ndarray) -> list[tuple[int, int]]:
    """Longest low-cost chain of (music index, motion index) anchors (see module doc)."""
    nm, na = len(motion_t), len(music_t)
    if nm < 2 or na < 2:
        return []
    score = np.full((na, nm), -np.inf)
    back = np.full((na, nm, 2), -1, dtype=int)
    score[:, :] = 0.0  # any pair may start a chain
    for i in range(na):
        for j in range(nm):
            if not np.isfinite(score[i, j]):
                continue
            for di in (1, 2):
                for dj in (1, 2):
                    i2, j2 = i + di, j + dj
                    if i2 >= na or j2 >= nm:
                        continue
                    rate = (motion_t[j2] - motion_t[j]) / (music_t[i2] - music_t[i])
                    if not MIN_RATE <= rate <= MAX_RATE:
                        continue
                    s = score[i, j] + 1.0 - 4.0 * np.log(rate) ** 2 - 0.3 * (dj - 1)
                    if s > score[i2, j2]:
                        score[i2, j2] = s
                        back[i2, j2] = (i, j)
    i, j = (int(k) for k in np.unravel_index(int(np.argmax(score)), score.shape))
    chain = [(i, j)]
    while back[i, j, 0] >= 0:
        i, j = (int(k) for k in back[i, j])
        chain.append((i, j))
    return chain[::-1] if len(chain) >= 2 else []


def warp_to_music(motion: SmplMotion, music_beats: np.ndarray, music_len: float) -> Warp | None:
    """Warp `motion` (60 FPS) onto `music_beats` (s); None if fewer than 3 beats match."""
    from scipy.interpolate import PchipInterpolator

    kb = motion_beats(motion.joints()) / motion.fps
    chain = match_beats(kb, np.asarray(music_beats))
    if len(chain) < 3:
        return None
    a = np.array([music_beats[i] for i, _ in chain])
    m = np.array([kb[j] for _, j in chain])
    # Before the first and after the last anchor, play at the mean rate.
    rate = (m[-1] - m[0]) / (a[-1] - a[0])
    head = min(m[0] / rate, a[0])
    tail = min((motion.duration - m[-1]) / rate, music_len - a[-1])
    a = np.concatenate([[a[0] - head], a, [a[-1] + tail]])
    m = np.concatenate([[m[0] - head * rate], m, [m[-1] + tail * rate]])
    keep = np.concatenate([[True], np.diff(a) > 1e-6])
    a, m = a[keep], m[keep]
    f = PchipInterpolator(a, m)
    t = np.arange(a[0], a[-1], 1.0 / FPS)
    # The cubic can overshoot the rate bounds between anchors: clip the local rate and
    # integrate it again (anchors move by a few milliseconds at most).
    local = np.clip(np.diff(f(t)) * FPS, MIN_RATE, MAX_RATE)
    motion_t = f(t[0]) + np.concatenate([[0.0], np.cumsum(local) / FPS])
    warped = motion.sample(motion_t * motion.fps, FPS)
    return Warp(float(a[0]), warped, len(chain), (float(local.min()), float(local.max())))


def pairing_beat_align(motion: SmplMotion, beats_s: np.ndarray) -> float:
    """BeatAlign (motion->music) of a motion against music beats given in seconds."""
    return beat_align(motion_beats(motion.joints()), np.asarray(beats_s) * motion.fps, motion.fps)


@dataclass
class MusicTrack:
    name: str
    audio: np.ndarray  # mono float32 at 48 kHz
    beats: np.ndarray  # seconds


def demo_tracks(seeds: list[int], seconds: float) -> list[MusicTrack]:
    genres = sorted(GENRES)
    out = []
    for s in seeds:
        g = genres[s % len(genres)]
        rng = np.random.default_rng(s)
        tr = DemoTrack(g, seed=s, bpm=float(rng.uniform(80, 140)))
        audio, beats = tr.render(seconds)
        out.append(MusicTrack(f"demo-{g}-{s}-{tr.bpm:.0f}bpm", audio, beats))
    return out


def file_track(path: Path) -> MusicTrack:
    audio = read_audio(path, 48000)
    return MusicTrack(path.stem, audio, np.asarray(track_audio(audio).beats))


def build_pairs(
    motions: dict[str, SmplMotion],
    train_music: list[MusicTrack],
    val_music: list[MusicTrack],
    val_motions: set[str],
    out: Path,
    per_motion: int = 6,
    mirror: bool = True,
    seed: int = 0,
    calm: float = 1.0,
) -> dict:
    """Write the paired folder; return a summary with BeatAlign of warped vs random pairs.
    `calm` < 1 follows the music's energy (module docstring, step 4)."""
    import soundfile as sf

    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    cache: dict[str, np.ndarray] = {}

    def loudness(track: MusicTrack) -> np.ndarray:
        if track.name not in cache:
            cache[track.name] = loudness_db(track.audio)
        return cache[track.name]

    val_names: list[str] = []
    pairs = 0
    report: dict[str, list[float]] = {"warped_beat_align": [], "random_beat_align": []}
    for n, (mname, motion) in enumerate(sorted(motions.items())):
        say(f"pairs: {mname} ({n + 1} of {len(motions)}) onto the music")
        is_val = mname in val_motions
        pool = val_music if is_val else train_music
        picks = rng.choice(len(pool), size=min(per_motion, len(pool)), replace=False)
        for k in picks:
            track = pool[int(k)]
            music_len = len(track.audio) / 48000
            w = warp_to_music(motion, track.beats, music_len)
            if w is None:
                log.info("%s on %s: too few beats match", mname, track.name)
                continue
            start = w.music_start
            lead = min(MUSIC_LEAD_S, start)
            s0, s1 = int((start - lead) * 48000), int((start + w.motion.duration) * 48000)
            beats_rel = (
                track.beats[(track.beats >= start) & (track.beats < start + w.motion.duration)]
                - start
            )
            report["warped_beat_align"].append(pairing_beat_align(w.motion, beats_rel))
            # Random pairing: the same motion, unwarped, on the same music at this start.
            plain = motion.slice(0, min(len(motion), len(w.motion)))
            report["random_beat_align"].append(pairing_beat_align(plain, beats_rel))
            danced = w.motion
            if calm < 1.0:
                f0 = int(round(start * FPS))
                rel = loudness(track)[f0 : f0 + len(danced)]
                danced = follow_energy(danced, rel, calm)
            variants = [("", danced)] + ([("-mirror", danced.mirrored())] if mirror else [])
            for suffix, mot in variants:
                name = f"{mname}{suffix}--{track.name}"
                save_npz(mot, out / f"{name}.npz")
                with np.load(out / f"{name}.npz") as d:
                    arrays = dict(d)
                np.savez_compressed(out / f"{name}.npz", **arrays, music_offset_s=np.float32(lead))
                sf.write(out / f"{name}.wav", track.audio[s0:s1], 48000, subtype="PCM_16")
                pairs += 1
                if is_val:
                    val_names.append(name)
    (out / "splits").mkdir(exist_ok=True)
    (out / "splits" / "val.txt").write_text("\n".join(val_names) + "\n")
    summary = {
        "pairs": pairs,
        "val_pairs": len(val_names),
        "warped_beat_align": float(np.mean(report["warped_beat_align"])),
        "random_beat_align": float(np.mean(report["random_beat_align"])),
    }
    (out / "pairing.json").write_text(json.dumps(summary, indent=1))
    return summary
