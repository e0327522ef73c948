"""Fuzzing the config reader: the shipped configs/default.toml mutated at the byte level
and value by value (each setting given a wrong type, an out-of-range, huge, NaN or
nested value, or an unknown key), read by `livedance config --config FILE`. Each case
ends with exit 0 or exit 4 naming the file (2/3 allowed for what is not a config), in its
time and memory bounds; none escapes with a traceback or hangs."""

import re
from pathlib import Path

import numpy as np
from fuzz import check, mutations, run_cases

DEFAULT = Path(__file__).resolve().parents[1] / "configs" / "default.toml"
VALUES = [
    '"x"',
    "-1",
    "0",
    "1e309",
    "nan",
    "inf",
    "-inf",
    "9223372036854775808",
    "[1, [2, [3]]]",
    "{a = 1}",
    "true",
    "1979-05-27T07:32:00Z",
    '"\\u0000"',
    "[]",
    "3.5",
    '"' + "a" * 5000 + '"',
]


def value_mutants(text: str, rng: np.random.Generator) -> list[str]:
    lines = text.splitlines()
    settings = [i for i, ln in enumerate(lines) if re.match(r"^\w+ = ", ln)]
    out = []
    for i in settings:
        for v in rng.choice(VALUES, 3, replace=False):
            mutated = list(lines)
            mutated[i] = lines[i].split(" = ")[0] + " = " + str(v)
            out.append("\n".join(mutated))
    out.append(text + "\n[nosuch]\nkey = 1\n")
    out.append(text.replace("[engine]", "[engine.deep]", 1))
    out.append(text + "\n" + "[a]\n" + "b = " + "[" * 5000 + "]" * 5000 + "\n")
    out.append(text.replace("[model]", "[audio]", 1))  # a table twice
    return out


def test_mutated_configs_end_in_a_config_or_a_named_error(tmp_path):
    rng = np.random.default_rng(4)
    text = DEFAULT.read_text()
    mutants = [text.encode()] + mutations(text.encode(), rng, 60)
    mutants += [m.encode() for m in value_mutants(text, rng)]
    cases, names = [], []
    for i, data in enumerate(mutants):
        f = tmp_path / f"c{i:03d}.toml"
        f.write_bytes(data)
        cases.append({"argv": ["config", "--config", str(f)]})
        names.append(f.name)
    results = run_cases(cases, timeout_s=5, total_s=180)
    counts = check(results, cases, names)
    assert results[0]["rc"] == 0  # the shipped config reads
    assert results[0]["peak_mb"] < 1000
    assert counts.get(4, 0) > 50 and counts.get(0, 0) > 5  # both outcomes reached
    assert set(counts) <= {0, 4}, counts  # a config is refused as a config (exit 4)
    print(f"config fuzz: {len(cases)} cases, exit codes {counts}")
