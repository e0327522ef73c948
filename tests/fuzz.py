"""Fuzzing the readers: mutated real files through the `livedance` command, many cases in
one child process (so each costs milliseconds, not an interpreter's start-up), each case
bounded in time (an alarm) and the child in memory (RLIMIT_AS). A case's outcome is its
exit code and stderr; an exception `main` lets out (what would print a traceback), a
hang past the alarm or a MemoryError is reported as such.

`mutations(data, rng, n)` makes byte-level mutants of a file (flips, truncations,
duplicated and deleted spans, interesting integers written over fields); the per-format
tests add structural ones."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
EXIT_OK_OR_NAMED = {0, 2, 3, 4}
INTERESTING = [0, 1, -1, 0x7FFFFFFF, -0x80000000, 0xFFFFFFFF, 0x7FFF, 0xFFFF, 1 << 20, 255]


def mutations(data: bytes, rng: np.random.Generator, n: int) -> list[bytes]:
    out = []
    L = len(data)
    for k in range(n):
        b = bytearray(data)
        op = k % 6
        if op == 0:  # flip random bytes
            for i in rng.integers(0, L, int(rng.integers(1, 9))):
                b[i] ^= 1 << int(rng.integers(0, 8))
        elif op == 1:  # cut short
            b = b[: int(rng.integers(0, L))]
        elif op == 2:  # an interesting 32-bit integer over 4 bytes (a size, a count)
            i = int(rng.integers(0, max(1, L - 4)))
            v = INTERESTING[int(rng.integers(0, len(INTERESTING)))] & 0xFFFFFFFF
            b[i : i + 4] = v.to_bytes(4, "little" if rng.integers(0, 2) else "big")
        elif op == 3:  # a span duplicated
            i, j = sorted(int(x) for x in rng.integers(0, L, 2))
            b[j:j] = b[i : min(j, i + 4096)]
        elif op == 4:  # a span deleted
            i = int(rng.integers(0, L))
            del b[i : i + int(rng.integers(1, 256))]
        else:  # random bytes over a span
            i = int(rng.integers(0, L))
            k2 = int(rng.integers(1, 64))
            b[i : i + k2] = rng.integers(0, 256, k2, dtype=np.uint8).tobytes()
        out.append(bytes(b))
    return out


def run_cases(
    cases: list[dict], timeout_s: float = 5.0, mem_mb: int = 3072, total_s: float = 120
) -> list[dict]:
    """Each case: {"argv": [...], "files": [paths whose outputs to check]}. Returns, per
    case: rc (or None), stderr, seconds, "escaped" (the exception main let out), "hang",
    and the child's peak RSS in MB ("peak_mb", on every result)."""
    spec = json.dumps({"cases": cases, "timeout_s": timeout_s, "mem_mb": mem_mb})
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve())],
        input=spec,
        capture_output=True,
        text=True,
        timeout=total_s,
        cwd=HERE.parent,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _peak_rss_mb(resource) -> float:
    """This process's own peak RSS. Linux's ru_maxrss carries the parent's across the
    spawn (the mm it was forked from: a pytest holding CUDA torch is over 1 GB), so the
    kernel's high-water mark of this image is read where it exists."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _child() -> None:
    import contextlib
    import io
    import resource
    import signal
    import time
    import traceback

    spec = json.loads(sys.stdin.read())
    lim = spec["mem_mb"] << 20
    resource.setrlimit(resource.RLIMIT_AS, (lim, lim))

    class Hang(BaseException):
        pass

    def alarm(*_):
        raise Hang

    signal.signal(signal.SIGALRM, alarm)
    from livedance.cli import main

    results = []
    for case in spec["cases"]:
        err, out = io.StringIO(), io.StringIO()
        res: dict = {"rc": None, "escaped": None, "hang": False}
        t0 = time.monotonic()
        signal.setitimer(signal.ITIMER_REAL, spec["timeout_s"])
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                res["rc"] = main(case["argv"])
        except SystemExit as exc:  # argparse: a bad command line
            res["rc"] = exc.code if isinstance(exc.code, int) else 2
        except Hang:
            res["hang"] = True
        except BaseException:  # noqa: BLE001 - what the real command would print a traceback for
            res["escaped"] = traceback.format_exc()[-2000:]
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        res["seconds"] = time.monotonic() - t0
        res["stderr"] = err.getvalue()[-4000:]
        res["stdout_len"] = len(out.getvalue())
        results.append(res)
    peak = _peak_rss_mb(resource)
    for r in results:
        r["peak_mb"] = peak
    os.write(1, ("\n" + json.dumps(results) + "\n").encode())


def check(results: list[dict], cases: list[dict], names: list[str]) -> dict:
    """Assert every case ended with 0 or a named error (2/3/4 and one of `names[i]` in
    its stderr), none escaped main, none hung. Returns counts by exit code."""
    bad = []
    counts: dict = {}
    for i, (r, c) in enumerate(zip(results, cases, strict=True)):
        counts[r["rc"]] = counts.get(r["rc"], 0) + 1
        why = None
        if r["hang"]:
            why = "hung"
        elif r["escaped"]:
            why = "escaped main:\n" + r["escaped"]
        elif r["rc"] not in EXIT_OK_OR_NAMED:
            why = f"exit {r['rc']}"
        elif r["rc"] != 0 and names[i] not in r["stderr"]:
            why = f"exit {r['rc']} without naming {names[i]}"
        elif "Traceback" in r["stderr"]:
            why = "printed a traceback"
        if why:
            bad.append(f"case {i} {c['argv']}: {why}\n{r['stderr'][-600:]}")
    assert not bad, "\n\n".join(bad[:5]) + f"\n({len(bad)} of {len(results)} cases)"
    return counts


if __name__ == "__main__":
    _child()
