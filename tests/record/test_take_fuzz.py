"""Fuzzing the take readers: a real take (a 2-s show recorded by `livedance run`) with its
stream.ldr mutated at the byte level (the CRC finds it: damage) and record by record
behind a valid CRC (payload bytes, sizes, kinds, JSON values: what only the decoder can
refuse), and its session.json mutated in bytes and values, read by `livedance
export-motion` to npz and BVH. Each case ends with exit 0 (the take up to the damage,
finite motion) or a named error (exit 2/3/4 naming the take), in its time and memory
bounds; none escapes with a traceback or hangs."""

import json
import shutil
import struct
import zlib

import numpy as np
import pytest
from fuzz import INTERESTING, check, mutations, run_cases
from helpers import run_cli

from livedance.record.stream import HEAD, MAGIC


@pytest.fixture(scope="module")
def real_take(tiny_model, tmp_path_factory):
    d = tmp_path_factory.mktemp("take")
    run_cli(
        "run",
        "--input",
        "demo:house",
        "--model",
        tiny_model,
        "--no-window",
        "-q",
        "--duration",
        "2",
        "--record",
        d / "rec",
        "--set",
        "record.audio=false",
    )
    return d / "rec" / "take-001"


def records(data: bytes) -> list[tuple[int, bytes]]:
    out, pos = [], len(MAGIC)
    while pos < len(data):
        n, _crc, kind = HEAD.unpack_from(data, pos)
        out.append((kind, data[pos + HEAD.size : pos + HEAD.size + n]))
        pos += HEAD.size + n
    return out


def frame(kind: int, payload: bytes) -> bytes:
    return HEAD.pack(len(payload), zlib.crc32(bytes([kind]) + payload), kind) + payload


JSON_VALUES = [None, -1, 2**40, 1e308, "x", [], {}, [[[[1]]]], "\ud800", True, 1.5, ""]


def record_mutants(data: bytes, rng: np.random.Generator, n: int) -> list[bytes]:
    recs = records(data)
    out = []
    for k in range(n):
        rs = list(recs)
        i = int(rng.integers(0, len(rs)))
        kind, p = rs[i]
        op = k % 7
        if op == 0:  # payload bytes flipped, CRC made good
            b = bytearray(p)
            for j in rng.integers(0, len(b), 4):
                b[j] ^= 0xFF
            rs[i] = (kind, bytes(b))
        elif op == 1:  # an interesting integer in the payload (frame, counts)
            b = bytearray(p)
            j = int(rng.integers(0, max(1, len(b) - 8)))
            v = int(rng.choice(INTERESTING)) & 0xFFFFFFFF
            b[j : j + 4] = struct.pack("<I", v)
            rs[i] = (kind, bytes(b))
        elif op == 2:  # payload cut or grown
            rs[i] = (kind, p[: int(rng.integers(0, len(p)))] if rng.integers(0, 2) else p + p)
        elif op == 3:  # another kind
            rs[i] = (int(rng.integers(0, 8)), p)
        elif op == 4:  # a float in a pose made extreme (NaN, inf, huge, zero)
            b = bytearray(p)
            j = 28 + 4 * int(rng.integers(0, 243))
            if j + 4 <= len(b):
                v = rng.choice([np.nan, np.inf, -np.inf, 3.4e38, 0.0, 1e-45])
                b[j : j + 4] = np.float32(v).tobytes()
            rs[i] = (kind, bytes(b))
        elif op == 5:  # a JSON event or control with a value of the wrong type
            js = [j for j, (kd, _) in enumerate(rs) if kd in (2, 3)]
            j = int(rng.choice(js))
            obj = json.loads(rs[j][1])
            key = str(rng.choice(sorted(obj)))
            obj[key] = JSON_VALUES[int(rng.integers(0, len(JSON_VALUES)))]
            rs[j] = (rs[j][0], json.dumps(obj).encode())
        else:  # records swapped, duplicated or dropped
            j = int(rng.integers(0, len(rs)))
            if rng.integers(0, 3) == 0:
                rs[i], rs[j] = rs[j], rs[i]
            elif rng.integers(0, 2):
                rs[i:i] = rs[i : i + 50]
            else:
                del rs[i : i + 30]
        out.append(MAGIC + b"".join(frame(kd, pl) for kd, pl in rs))
    return out


def meta_mutants(text: str, rng: np.random.Generator) -> list[bytes]:
    meta = json.loads(text)
    out = []
    for key in sorted(meta):
        for v in rng.choice(len(JSON_VALUES), 3, replace=False):
            m = dict(meta)
            m[key] = JSON_VALUES[int(v)]
            out.append(json.dumps(m).encode())
    for raw in ('{"fps": NaN}', '{"fps": Infinity}', '{"format": 2}', "[" * 100000, "\xff\xfe"):
        out.append(raw.encode("utf-8", "surrogateescape") if raw != "\xff\xfe" else b"\xff\xfe{")
    out.append(b"")
    return out


def test_mutated_takes_export_up_to_the_damage_or_fail_by_name(real_take, tmp_path):
    rng = np.random.default_rng(7)
    stream = (real_take / "stream.ldr").read_bytes()
    meta = (real_take / "session.json").read_text()
    takes = [(stream, meta.encode())]
    takes += [(m, meta.encode()) for m in mutations(stream, rng, 20)]
    takes += [(m, meta.encode()) for m in record_mutants(stream, rng, 56)]
    takes += [(stream, m) for m in mutations(meta.encode(), rng, 15) + meta_mutants(meta, rng)]
    cases, names, outs = [], [], []
    for i, (s, m) in enumerate(takes):
        d = tmp_path / f"t{i:03d}"
        d.mkdir()
        (d / "stream.ldr").write_bytes(s)
        (d / "session.json").write_bytes(m)
        shutil.copy(real_take / "config.toml", d)
        for ext in ("npz", "bvh"):
            out = tmp_path / f"t{i:03d}.{ext}"
            cases.append({"argv": ["export-motion", str(d), "--out", str(out)]})
            names.append(d.name)
            outs.append(out)
    results = run_cases(cases, timeout_s=10, total_s=300)
    counts = check(results, cases, names)
    assert results[0]["rc"] == 0 and results[1]["rc"] == 0  # the real take exports
    assert results[0]["peak_mb"] < 1500
    assert max(r["seconds"] for r in results) < 10
    written = 0
    for out in outs:  # what was written is finite: never NaN in a BVH or npz
        if not out.exists():
            continue
        written += 1
        if out.suffix == ".npz":
            with np.load(out) as z:
                for k in z.files:
                    if z[k].dtype.kind == "f":
                        assert np.isfinite(z[k]).all(), (out, k)
        else:
            text = out.read_text().lower()
            assert "nan" not in text and "inf" not in text, out
    assert written > 100 and counts.get(3, 0) + counts.get(0, 0) == len(cases)
    print(f"take fuzz: {len(cases)} cases, exit codes {counts}, {written} exports")


@pytest.mark.parametrize(
    "span, why",
    [
        (["--from", "nan"], "argument --from: nan: expected a finite number"),
        (["--from", "30", "--to", "10"], "--from 30 is not before --to 10"),
        (["--from", "1e308"], "the take is 2."),
        (["--to", "-1"], "argument --to: -1: expected more than 0"),
    ],
)
def test_replay_refuses_a_span_that_leaves_nothing(real_take, span, why):
    # each of these replayed 0 frames with rc 0 and no word on why
    proc = run_cli("replay", real_take, "--no-window", *span, check=False, timeout=60)
    assert proc.returncode == 2 and why in proc.stderr, proc.stderr[-500:]
    assert "Traceback" not in proc.stderr
