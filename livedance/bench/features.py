"""`livedance bench features`: feature cost per frame and beat-tracker accuracy, side by side
with plain aubio tempo (causal, same audio) and librosa's offline beat_track.

The labelled clips come from the demo generator with seeds the tracker was not tuned on
(its tuning used seeds 1, 2 and 100), plus the shared 808 loop (120 BPM, a kick on every
beat from t = 0). Scores are mir_eval's: F-measure (+-70 ms), CMLt and AMLt, computed
with mir_eval's default of ignoring the first 5 s.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from livedance.audio.demo import DemoTrack
from livedance.audio.filesource import read_audio
from livedance.features.extractor import FeatureExtractor, track_audio
from livedance.progress import say

SR = 48000

# The real-music set: reference name -> file in the music folder (../shared/data/music).
# References (beats, bars, madmom's online tracker) are text files beside the tests,
# made by tests/data/beats/make_references.py with madmom's offline RNN+DBN trackers.
REAL_SONGS = {
    "vibe_ace": "Kevin_MacLeod_-_Vibe_Ace.ogg",
    "lets_go_fishin": "Karissa_Hobbs_-_Lets_Go_Fishin.ogg",
    "hungarian_dance_5": "Hungarian_Dance_number_5_-_Allegro_in_F_sharp_minor_(string_orchestra).ogg",  # noqa: E501 - a file name
    "808_kick_120": "808kick120bpm.mp3",
}
# Songs whose bar references are reviewed: madmom's downbeat tracker runs "Let's Go
# Fishin'" at 176 BPM (its beat tracker and every other reference at 88), so its bars
# are half bars of the beat reference; the 808 loop is one kick per beat, with nothing
# that marks a bar. Neither is scored for downbeats.
BAR_REVIEWED = ("vibe_ace", "hungarian_dance_5")


@dataclass
class Clip:
    name: str
    audio: np.ndarray
    beats: np.ndarray | None  # None: tempo label only
    bpm: float | None = None


def demo_clips(quick: bool = False) -> list[Clip]:
    secs = 25.0 if quick else 60.0
    specs = [
        ("club_house", "house", 1000),
        ("club_techno", "techno", 1001),
        ("swung_house", "swung_house", 1002),
        ("boom_bap", "boom_bap", 1003),
        ("breakbeat", "breakbeat", 1004),
        ("funk", "funk", 1005),
        ("disco", "disco", 1006),
        ("live_drums", "live_drums", 1007),
    ]
    if quick:
        specs = specs[2:5]
    clips = []
    for name, genre, seed in specs:
        tr = DemoTrack(genre, seed=seed, sample_rate=SR)
        audio, beats = tr.render(secs)
        clips.append(Clip(name, audio, beats, tr.bpm))
    if quick:
        return clips
    tr = DemoTrack("house", seed=1100, bpm=96, bpm_end=132, ramp_bars=24, sample_rate=SR)
    audio, beats = tr.render(60)
    clips.append(Clip("tempo_ramp_96_132", audio, beats))
    a = DemoTrack("techno", seed=1101, bpm=126, sample_rate=SR)
    b = DemoTrack("boom_bap", seed=1102, bpm=92, intro=False, sample_rate=SR)
    cut = 31.7  # not on a beat of either track
    a1, b1 = a.render(cut)
    a2, b2 = b.render(30)
    clips.append(
        Clip("new_track_126_to_92", np.concatenate([a1, a2]), np.concatenate([b1, b2 + cut]))
    )
    tr = DemoTrack("disco", seed=1103, bpm=120, sample_rate=SR)
    audio, beats = tr.render(80)  # bars 24-31 are a drumless breakdown
    clips.append(Clip("breakdown", audio, beats, 120.0))
    return clips


def shared_clips(music_dir: Path) -> list[Clip]:
    clips = []
    kick = music_dir / "808kick120bpm.mp3"
    if kick.exists():
        audio = read_audio(kick, SR)
        clips.append(Clip("808_kick_120", audio, np.arange(0, len(audio) / SR - 0.25, 0.5), 120.0))
    trumpet = music_dir / "sorohanro_-_solo-trumpet-06.ogg"
    if trumpet.exists():
        clips.append(Clip("trumpet_90", read_audio(trumpet, SR), None, 90.0))
    return clips


def aubio_beats(audio: np.ndarray, sr: int = SR) -> np.ndarray:
    import aubio

    win, hop = 1024, 512
    tempo = aubio.tempo("default", win, hop, sr)
    out = []
    pad = np.zeros(hop, dtype=np.float32)
    for i in range(0, len(audio), hop):
        block = audio[i : i + hop]
        if len(block) < hop:
            pad[:] = 0
            pad[: len(block)] = block
            block = pad
        if tempo(np.ascontiguousarray(block, dtype=np.float32))[0]:
            out.append(tempo.get_last_s())
    return np.array(out)


def librosa_beats(audio: np.ndarray, sr: int = SR) -> np.ndarray | None:
    try:
        import librosa
    except ImportError:
        return None
    y = librosa.resample(audio.astype(np.float32), orig_sr=sr, target_sr=22050)
    _, frames = librosa.beat.beat_track(y=y, sr=22050)
    return librosa.frames_to_time(frames, sr=22050)


def _scores(ref: np.ndarray, est: np.ndarray) -> dict[str, float]:
    import mir_eval

    s = mir_eval.beat.evaluate(ref, est)
    return {
        "F": round(float(s["F-measure"]), 4),
        "CMLt": round(float(s["Correct Metric Level Total"]), 4),
        "AMLt": round(float(s["Any Metric Level Total"]), 4),
    }


def window_tempi(beats: np.ndarray, start: float, end: float, window: float = 10.0) -> list[float]:
    """The tempo (median beat interval) in each `window`-second window from start to end."""
    out = []
    beats = np.asarray(beats)
    for t in np.arange(start, end - 1e-9, window):
        b = beats[(beats >= t) & (beats < t + window)]
        out.append(round(float(60.0 / np.median(np.diff(b))), 1) if len(b) > 2 else 0.0)
    return out


def _downbeat_f(ref: np.ndarray, est: np.ndarray | list[float]) -> float:
    import mir_eval

    return round(
        float(
            mir_eval.beat.f_measure(
                mir_eval.beat.trim_beats(np.asarray(ref)), mir_eval.beat.trim_beats(np.asarray(est))
            )
        ),
        4,
    )


def real_music(music_dir: Path, refs_dir: Path) -> dict:
    """Per real song: F, CMLt, AMLt against the reference beats, downbeat F against the
    reference bars (where reviewed), the tempo per 10 s, for this tracker, plain aubio,
    librosa and madmom's online tracker (its beats precomputed: madmom is not a
    dependency); and the means."""

    songs: dict = {}
    for name, fname in REAL_SONGS.items():
        path, ref_path = music_dir / fname, refs_dir / f"{name}.beats.txt"
        if not path.exists() or not ref_path.exists():
            continue
        audio = read_audio(path, SR)
        # The stream goes on for a moment after the file: a beat on its last frame fires.
        audio = np.concatenate([audio, np.zeros(SR // 4, np.float32)])
        ref = np.loadtxt(ref_path, ndmin=1)
        bars = np.loadtxt(refs_dir / f"{name}.bars.txt", ndmin=2)
        ref_down = bars[bars[:, 1] == 1, 0]
        dur = len(audio) / SR
        row: dict = {
            "reference_bpm": round(float(60.0 / np.median(np.diff(ref))), 1),
            "seconds": round(dur, 1),
        }
        rep = track_audio(audio, SR)
        est = {"livedance": np.array(rep.beats), "aubio": aubio_beats(audio)}
        lib = librosa_beats(audio)
        if lib is not None:
            est["librosa"] = lib
        online = refs_dir / f"{name}.madmom_online.txt"
        if online.exists():
            est["madmom_online"] = np.loadtxt(online, ndmin=1)
        for tname, b in est.items():
            row[tname] = {**_scores(ref, b), "tempo_per_10s": window_tempi(b, 0.0, dur)}
        if name in BAR_REVIEWED:
            row["livedance"]["downbeat_F"] = _downbeat_f(ref_down, rep.downbeats)
        songs[name] = row
    if not songs:
        return {}
    means = {}
    for tname in ("livedance", "aubio", "librosa", "madmom_online"):
        rows = [r[tname] for r in songs.values() if tname in r]
        if rows:
            means[tname] = {
                k: round(float(np.mean([r[k] for r in rows])), 4) for k in ("F", "CMLt", "AMLt")
            }
    dfs = [r["livedance"]["downbeat_F"] for r in songs.values() if "downbeat_F" in r["livedance"]]
    if dfs:
        means["livedance"]["downbeat_F"] = round(float(np.mean(dfs)), 4)
    return {"songs": songs, "mean": means}


def demo_downbeats(quick: bool = False) -> dict:
    """Downbeat F of this tracker on demo tracks (bars of 4 from t = 0)."""

    specs = [
        ("house", 1000),
        ("techno", 1001),
        ("swung_house", 1002),
        ("boom_bap", 1003),
        ("breakbeat", 1004),
        ("funk", 1005),
        ("disco", 1006),
        ("live_drums", 1007),
    ]
    if quick:
        specs = specs[3:6]
    out = {}
    for genre, seed in specs:
        audio, beats = DemoTrack(genre, seed=seed, sample_rate=SR).render(25 if quick else 60)
        out[genre] = _downbeat_f(beats[::4], track_audio(audio, SR).downbeats)
    return {"clips": out, "mean_F": round(float(np.mean(list(out.values()))), 4)}


# DJ cuts from one track to the next (genre, BPM), 16 s each, with seeds no tuning used.
CUT_SET = (
    ("house", 84.0),
    ("techno", 128.0),
    ("breakbeat", 174.0),
    ("funk", 100.0),
    ("disco", 150.0),
    ("boom_bap", 92.0),
    ("house", 124.0),
    ("techno", 140.0),
    ("breakbeat", 110.0),
)
LOCK_TOLERANCE = 0.04  # the tracker's tempo within 4 % of 1/2, 1 or 2x the new track's
LEVELS = (0.5, 1.0, 2.0)


def relock_times(quick: bool = False, piece_s: float = 16.0) -> dict:
    """After each cut of CUT_SET: how long (s, and bars of the new track) until the
    tracker's tempo is the new track's (at 1/2, 1 or 2x) and stays so to the next cut."""
    parts, spans, t = [], [], 0.0
    for k, (genre, bpm) in enumerate(CUT_SET[:4] if quick else CUT_SET):
        tr = DemoTrack(genre, seed=1400 + k, bpm=bpm, breakdowns=False, intro=False, sample_rate=SR)
        a, _ = tr.render(piece_s)
        parts.append(a[: int(piece_s * SR)])
        spans.append((t, bpm, genre))
        t += piece_s
    audio = np.concatenate(parts)
    ex = FeatureExtractor(SR)
    hop = ex.hop
    n = len(audio) // hop
    tempo = np.empty(n)
    for i in range(n):
        ex.process(audio[i * hop : (i + 1) * hop])
        tempo[i] = ex.beat.bpm
    fps = SR / hop
    times = np.arange(1, n + 1) / fps
    cuts: list[dict] = []
    locks: list[tuple[float, float]] = []  # (s, bars) of each cut that re-locked
    for t0, b, genre in spans[1:]:
        seg = (times > t0) & (times <= t0 + piece_s)
        err = np.min([np.abs(np.log(np.maximum(tempo[seg], 1.0) / (b * m))) for m in LEVELS], 0)
        off = np.flatnonzero(err > LOCK_TOLERANCE)
        if len(off) and off[-1] == seg.sum() - 1:  # still off at the next cut
            cuts.append({"to": f"{genre} {b:.0f} BPM", "lock_s": None, "lock_bars": None})
            continue
        lock = float((off[-1] + 1) / fps) if len(off) else 0.0
        locks.append((lock, lock * b / 240.0))
        cuts.append(
            {
                "to": f"{genre} {b:.0f} BPM",
                "lock_s": round(lock, 2),
                "lock_bars": round(locks[-1][1], 2),
            }
        )
    return {
        "cuts": cuts,
        "unlocked": len(cuts) - len(locks),
        "median_lock_s": round(float(np.median([s for s, _ in locks])), 2) if locks else None,
        "max_lock_bars": round(max(bars for _, bars in locks), 2) if locks else None,
        "within_two_bars": int(sum(bars <= 2.0 for _, bars in locks)),
    }


def _tempo(beats: np.ndarray) -> float:
    return round(float(60.0 / np.median(np.diff(beats))), 2) if len(beats) > 2 else 0.0


def feature_cost_us(seconds: float = 20.0) -> dict[str, float]:
    audio, _ = DemoTrack("house", seed=7, sample_rate=SR).render(seconds)
    ex = FeatureExtractor(SR)
    hop = ex.hop
    times = np.empty(len(audio) // hop)
    for i in range(len(times)):
        block = audio[i * hop : (i + 1) * hop]
        t0 = time.perf_counter()
        ex.process(block)
        times[i] = time.perf_counter() - t0
    times *= 1e6
    return {
        "p50": round(float(np.percentile(times, 50)), 1),
        "p99": round(float(np.percentile(times, 99)), 1),
    }


def run_bench(
    music_dir: Path | None = None, quick: bool = False, refs_dir: Path | None = None
) -> dict:
    clips = demo_clips(quick)
    if music_dir is not None:
        clips += shared_clips(music_dir)
    locks: list[int] = []  # tempo locks per clip, ours

    def ours(clip_audio: np.ndarray) -> np.ndarray:
        rep = track_audio(clip_audio, SR)
        locks.append(rep.tempo_locks)
        return np.array(rep.beats)

    trackers: dict[str, Callable[[np.ndarray], np.ndarray | None]] = {
        "livedance": ours,
        "aubio": aubio_beats,
        "librosa": librosa_beats,
    }
    result: dict = {"feature_us_per_frame": feature_cost_us(8.0 if quick else 20.0), "tracker": {}}
    for tname, fn in trackers.items():
        say(f"bench features: {tname} over {len(clips)} clips")
        per_clip: dict[str, dict] = {}
        tempo_only: dict[str, dict] = {}
        for clip in clips:
            est = fn(clip.audio)
            if est is None:
                break
            if clip.beats is None:
                tempo_only[clip.name] = {"tempo_bpm": _tempo(est), "true_bpm": clip.bpm}
                continue
            per_clip[clip.name] = {**_scores(clip.beats, est), "tempo_bpm": _tempo(est)}
        if not per_clip:
            result["tracker"][tname] = {"error": "not installed"}
            continue
        result["tracker"][tname] = {
            "mean_F": round(float(np.mean([c["F"] for c in per_clip.values()])), 4),
            "mean_AMLt": round(float(np.mean([c["AMLt"] for c in per_clip.values()])), 4),
            "clips": per_clip,
            "tempo_only": tempo_only,
        }
    result["downbeats_demo"] = demo_downbeats(quick)
    say("bench features: re-locking after DJ cuts")
    result["relock"] = relock_times(quick)
    # A steady clip (one track, one tempo) locks once: any further re-lock is a false cut.
    steady = [
        n
        for c, n in zip(clips, locks, strict=True)
        if c.beats is not None and not c.name.startswith(("tempo_ramp", "new_track"))
    ]
    result["relock"]["false_relocks_steady_clips"] = int(sum(max(n - 1, 0) for n in steady))
    result["relock"]["steady_clips"] = len(steady)
    if music_dir is not None and refs_dir is not None and not quick:
        result["real_music"] = real_music(music_dir, refs_dir)
    return result


def format_bench(res: dict) -> str:
    cost = res["feature_us_per_frame"]
    lines = [
        f"feature extraction: p50 {cost['p50']} us/frame, p99 {cost['p99']} us/frame "
        f"(budget 1000 us)",
        "",
    ]
    names = list(res["tracker"])
    ok = [n for n in names if "clips" in res["tracker"][n]]
    if not ok:
        return "\n".join(lines)
    clips = list(res["tracker"][ok[0]]["clips"])
    head = f"{'clip':22s}" + "".join(f"{n:>24s}" for n in ok)
    lines += ["beat tracking: F / CMLt / AMLt", head]
    for c in clips:
        row = f"{c:22s}"
        for n in ok:
            s = res["tracker"][n]["clips"][c]
            row += f"{s['F']:>10.3f} {s['CMLt']:.3f} {s['AMLt']:.3f}"
        lines.append(row)
    lines.append(
        f"{'mean F / AMLt':22s}"
        + "".join(
            f"{res['tracker'][n]['mean_F']:>10.3f}       {res['tracker'][n]['mean_AMLt']:.3f}"
            for n in ok
        )
    )
    for n in ok:
        for c, t in res["tracker"][n]["tempo_only"].items():
            lines.append(f"{n}: {c} tempo {t['tempo_bpm']} BPM (labelled {t['true_bpm']})")
    for n in names:
        if n not in ok:
            lines.append(f"{n}: {res['tracker'][n]['error']}")
    db = res.get("downbeats_demo")
    if db:
        lines += [
            "",
            "downbeat F on demo tracks: "
            + "  ".join(f"{k} {v:.2f}" for k, v in db["clips"].items())
            + f"  (mean {db['mean_F']:.3f})",
        ]
    rl = res.get("relock")
    if rl:
        lines += [
            "",
            "re-lock after a cut (s / bars of the new track): "
            + "  ".join(
                f"{c['to']} {c['lock_s']} / {c['lock_bars']}"
                if c["lock_s"] is not None
                else f"{c['to']} never"
                for c in rl["cuts"]
            ),
            f"within two bars: {rl['within_two_bars']} of {len(rl['cuts'])}, "
            f"median {rl['median_lock_s']} s, slowest {rl['max_lock_bars']} bars; "
            f"false re-locks on {rl['steady_clips']} steady clips: "
            f"{rl['false_relocks_steady_clips']}",
        ]
    real = res.get("real_music")
    if real:
        trackers = list(real["mean"])
        lines += [
            "",
            "real music, against madmom's offline references: F / CMLt / AMLt (downbeat F)",
            f"{'song':20s}" + "".join(f"{n:>24s}" for n in trackers),
        ]
        for song, row in real["songs"].items():
            cells = ""
            for n in trackers:
                s = row.get(n)
                cells += f"{s['F']:>10.3f} {s['CMLt']:.3f} {s['AMLt']:.3f}" if s else f"{'-':>24s}"
            extra = row["livedance"].get("downbeat_F")
            lines.append(f"{song:20s}{cells}" + (f"  ({extra:.2f})" if extra is not None else ""))
        lines.append(
            f"{'mean':20s}"
            + "".join(
                f"{real['mean'][n]['F']:>10.3f} {real['mean'][n]['CMLt']:.3f} "
                f"{real['mean'][n]['AMLt']:.3f}"
                for n in trackers
            )
        )
        for song, row in real["songs"].items():
            lines.append(
                f"{song}: livedance tempo per 10 s {row['livedance']['tempo_per_10s']}"
                f" (reference {row['reference_bpm']} BPM)"
            )
    return "\n".join(lines)
