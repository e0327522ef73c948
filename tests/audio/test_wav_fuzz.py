"""Fuzzing the audio file reader: real music (CC, tests/data/shared) written as a PCM16
mono and a float32 stereo WAV, mutated at the byte level and field by field in the
header (sizes, channel count, sample rate, sample format, chunk ids), read by `livedance
info` and `livedance features`. Each case ends with exit 0 (and finite features) or a
named error (exit 2/3/4 naming the file), in its time and memory bounds; none escapes
with a traceback or hangs."""

import struct

import numpy as np
import soundfile as sf
from fuzz import INTERESTING, check, mutations, run_cases

# Offsets of the canonical 44-byte PCM header's fields (RIFF size, fmt size, format,
# channels, rate, byte rate, block align, bits, data size).
FIELDS = [
    (4, "<I"),
    (16, "<I"),
    (20, "<H"),
    (22, "<H"),
    (24, "<I"),
    (28, "<I"),
    (32, "<H"),
    (34, "<H"),
    (40, "<I"),
]


def header_mutants(data: bytes, rng: np.random.Generator) -> list[bytes]:
    out = []
    for off, fmt in FIELDS:
        for v in rng.choice(INTERESTING, 3, replace=False):
            b = bytearray(data)
            mask = 0xFFFF if fmt == "<H" else 0xFFFFFFFF
            struct.pack_into(fmt, b, off, int(v) & mask)
            out.append(bytes(b))
    for cid in (b"RIFX", b"RIFF"[:3] + b"\0", b"WAVX"):
        out.append(cid + data[4:] if cid.startswith(b"RIF") else data[:8] + cid + data[12:])
    out.append(data[:44])  # a header and no samples
    out.append(data[:12])
    out.append(data[:44] + b"\xff\x7f" * 3)  # odd length
    return out


def test_mutated_wav_files_end_in_features_or_a_named_error(shared_data, tmp_path):
    src = shared_data / "music" / "Kevin_MacLeod_-_Vibe_Ace.ogg"
    # 1 s of it: the 230 cases end as those of 3 s did (exit 0: 153, exit 3: 77), in 2/3
    # of the time
    audio, sr = sf.read(src, frames=1 * 22050, dtype="float32", always_2d=True)
    pcm, flt = tmp_path / "pcm.wav", tmp_path / "float.wav"
    sf.write(pcm, audio[:, 0], sr, subtype="PCM_16")
    sf.write(flt, np.repeat(audio[:, :1], 2, axis=1), sr, subtype="FLOAT")
    rng = np.random.default_rng(6)
    mutants = [pcm.read_bytes()]
    for base in (pcm, flt):
        data = base.read_bytes()
        mutants += mutations(data, rng, 24) + header_mutants(data, rng)
    cases, names, outs = [], [], []
    for i, data in enumerate(mutants):
        f = tmp_path / f"w{i:03d}.wav"
        f.write_bytes(data)
        out = tmp_path / f"w{i:03d}.npy"
        cases += [{"argv": ["info", str(f)]}, {"argv": ["features", str(f), "--out", str(out)]}]
        names += [f.name, f.name]
        outs.append(out)
    results = run_cases(cases, timeout_s=10, total_s=240)
    counts = check(results, cases, names)
    assert results[0]["rc"] == 0 and results[1]["rc"] == 0  # the real file reads
    assert results[0]["peak_mb"] < 1500
    assert max(r["seconds"] for r in results) < 10
    made = 0
    for out in outs:
        if out.exists():
            assert np.isfinite(np.load(out)).all(), out
            made += 1
    assert counts.get(3, 0) > 10 and made > 10  # both outcomes reached
    print(f"WAV fuzz: {len(cases)} cases, exit codes {counts}, {made} feature files")
