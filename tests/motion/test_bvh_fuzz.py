"""Fuzzing the BVH reader: a real CMU capture (subject 05, cut to 121 frames) mutated at
the byte level and in its structure (counts, frame time, channels, nesting), read by
`livedance info` and `livedance convert`. Each case ends with exit 0 (and finite motion)
or a named error (exit 2/3/4 naming the file), in its time and memory bounds; none
escapes with a traceback or hangs."""

import re

import numpy as np
from fuzz import check, mutations, run_cases


def _small(cmu_bvh_files) -> str:
    src = cmu_bvh_files[0].read_text()
    head, motion = src.split("MOTION\n", 1)
    lines = motion.splitlines()
    frames = lines[2 : 2 + 121]
    return (
        head + "MOTION\n" + f"Frames: {len(frames)}\n" + lines[1] + "\n" + "\n".join(frames) + "\n"
    )


def structural(text: str, rng: np.random.Generator) -> list[str]:
    out = []
    for v in ("0", "-1", "1e9", "nan", "2147483648", "x", "99999999999999999999"):
        out.append(re.sub(r"Frames: \d+", f"Frames: {v}", text))
    for v in ("0", "-0.01", "nan", "inf", "1e-300", "100000", "1e300", ""):
        out.append(re.sub(r"Frame Time: \S+", f"Frame Time: {v}", text))
    for v in ("0", "7", "-3", "1000000", "3.5"):
        out.append(text.replace("CHANNELS 3", f"CHANNELS {v}", 1))
    out.append(text.replace("}", "", 3))  # unbalanced nesting
    out.append(text.replace("{", "{\n{", 2))
    joint = text[text.index("JOINT") : text.index("JOINT", text.index("JOINT") + 5)]
    out.append(text.replace(joint, joint * 50, 1))  # many more joints than channels
    motion = text.index("MOTION")
    out.append(text[:motion] + text[motion:].replace("0", "nan", 40))
    out.append(text[:motion] + text[motion:].replace(" ", " 1e39 ", 30))
    out.append(text[:motion])  # no motion at all
    out.append("HIERARCHY\n" + "JOINT a\n{\n" * 3000 + "}\n" * 3000)  # deep
    head, frames = text[:motion], text[motion:].split("\n")
    for v in ("1e30", "-1e30", "1e-40", "360000", "-0", "3.4e38"):  # values, not structure
        lines = list(frames)
        for i in rng.integers(3, len(lines) - 1, 20):
            vals = lines[i].split()
            if vals:
                vals[int(rng.integers(0, len(vals)))] = v
                lines[i] = " ".join(vals)
        out.append(head + "\n".join(lines))
    for _ in range(10):  # random lines dropped or doubled in the motion
        lines = text.splitlines()
        i = int(rng.integers(motion // 40, len(lines)))
        lines.insert(i, lines[i] + " 1.5") if rng.integers(0, 2) else lines.pop(i)
        out.append("\n".join(lines))
    return out


def test_mutated_bvh_files_end_in_motion_or_a_named_error(cmu_bvh_files, tmp_path):
    rng = np.random.default_rng(5)
    text = _small(cmu_bvh_files)
    mutants = [text.encode()] + mutations(text.encode(), rng, 90)
    mutants += [s.encode() for s in structural(text, rng)]
    cases, names, outs = [], [], []
    for i, data in enumerate(mutants):
        f = tmp_path / f"m{i:03d}.bvh"
        f.write_bytes(data)
        out = tmp_path / f"m{i:03d}.npz"
        cases += [
            {"argv": ["info", str(f)]},
            {"argv": ["convert", str(f), "--out", str(out), "-q"]},
        ]
        names += [f.name, f.name]
        outs.append(out)
    results = run_cases(cases, timeout_s=10, total_s=240)
    counts = check(results, cases, names)
    assert results[0]["peak_mb"] < 1500  # bounded: no case allocates without limit
    assert max(r["seconds"] for r in results) < 10
    converted = 0
    for out in outs:  # whatever was written is finite motion
        if out.exists():
            with np.load(out) as z:
                for k in z.files:
                    if z[k].dtype.kind == "f":
                        assert np.isfinite(z[k]).all(), (out, k)
            converted += 1
    assert results[1]["rc"] == 0  # the real file converts
    assert counts.get(3, 0) > 20 and converted > 5  # the mutants reached both outcomes
    print(f"BVH fuzz: {len(cases)} cases, exit codes {counts}, {converted} converted")
