"""Make the reference beats and downbeats of the real-music benchmark (tests/data/beats/).

Runs madmom 0.16.1 (RNNBeatProcessor + DBNBeatTrackingProcessor offline, its online
tracker for comparison, RNNDownBeatProcessor + DBNDownBeatTrackingProcessor for bars) in a
separate environment: madmom's models are CC BY-NC-SA, so it is never a livedance
dependency; only the beat times it finds are committed. Recipe: ../shared/PLATFORM.md.

    /tmp/mmvenv/bin/python tests/data/beats/make_references.py ../shared/data/music tests/data/beats
"""

import collections
import collections.abc
import sys
from pathlib import Path

import numpy as np

for _n in ("MutableSequence", "Sequence", "Iterable", "Mapping", "MutableMapping"):
    setattr(collections, _n, getattr(collections.abc, _n))
for _n, _t in (("float", float), ("int", int)):  # madmom 0.16.1 predates their removal
    setattr(np, _n, _t)

import madmom.features.downbeats as _db  # noqa: E402


def _asarray(a, *args, **kw):
    # 0.16.1 stacks (path, log-probability) pairs, ragged since numpy 1.24
    if isinstance(a, list) and a and isinstance(a[0], tuple):
        return np.asarray(a, dtype=object)
    return np.asarray(a, *args, **kw)


_db.np = type("np_shim", (), {k: getattr(np, k) for k in dir(np) if not k.startswith("__")})
_db.np.asarray = staticmethod(_asarray)
import soundfile as sf  # noqa: E402
from scipy.signal import resample_poly  # noqa: E402

SONGS = {  # file -> reference name; beats per bar madmom may choose
    "Kevin_MacLeod_-_Vibe_Ace.ogg": "vibe_ace",
    "Karissa_Hobbs_-_Lets_Go_Fishin.ogg": "lets_go_fishin",
    "Hungarian_Dance_number_5_-_Allegro_in_F_sharp_minor_(string_orchestra).ogg": "hungarian_dance_5",  # noqa: E501 - a file name
    "808kick120bpm.mp3": "808_kick_120",
}


def mono44k(path: Path) -> np.ndarray:
    x, sr = sf.read(str(path), dtype="float32", always_2d=True)
    x = x.mean(axis=1)
    if sr != 44100:
        from math import gcd

        g = gcd(44100, sr)
        x = resample_poly(x, 44100 // g, sr // g).astype(np.float32)
    return x


def main(music: Path, out: Path) -> None:
    from madmom.features.beats import DBNBeatTrackingProcessor, RNNBeatProcessor
    from madmom.features.downbeats import DBNDownBeatTrackingProcessor, RNNDownBeatProcessor

    out.mkdir(parents=True, exist_ok=True)
    for fname, name in SONGS.items():
        path = music / fname
        if not path.exists():
            print(f"skip {name}: {path} missing")
            continue
        wav = out / f"{name}.tmp.wav"
        sf.write(str(wav), mono44k(path), 44100)
        try:
            act = RNNBeatProcessor()(str(wav))
            beats = DBNBeatTrackingProcessor(fps=100)(act)
            on_act = RNNBeatProcessor(online=True)(str(wav))
            online = DBNBeatTrackingProcessor(fps=100, online=True)(on_act)
            dact = RNNDownBeatProcessor()(str(wav))
            bars = DBNDownBeatTrackingProcessor(beats_per_bar=[3, 4], fps=100)(dact)
        finally:
            wav.unlink()
        np.savetxt(out / f"{name}.beats.txt", beats, fmt="%.3f")
        np.savetxt(out / f"{name}.madmom_online.txt", online, fmt="%.3f")
        np.savetxt(out / f"{name}.bars.txt", bars, fmt=["%.3f", "%d"])
        bpm = 60 / np.median(np.diff(beats))
        meter = int(bars[:, 1].max())
        print(
            f"{name}: {len(beats)} beats, {bpm:.1f} BPM, {meter}/4, "
            f"{int((bars[:, 1] == 1).sum())} downbeats"
        )


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
