"""Imports run down the data flow (docs/architecture.md, "Packages"): config -> audio ->
features -> model -> engine -> {osc, render, record, control} -> show (the harness that
composes them) -> cli, with train, eval and bench as tools on top that nothing at run
time imports. Read from the source with ast (function-local
imports included), so a hidden upward import fails too."""

import ast
from collections import defaultdict
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "livedance"
RANK = {
    "errors": 0,
    "resource": 0,
    "progress": 0,
    "throttle": 0,
    "config": 1,
    "audio": 2,
    "features": 3,
    "motion": 3,
    "model": 4,
    "engine": 5,
    "osc": 6,
    "render": 6,
    "record": 6,
    "control": 6,
    "info": 7,
    "show": 7,
    "train": 8,
    "eval": 9,
    "bench": 9.5,
    "cli": 10,
    "__main__": 11,
}


def _imports():
    for f in sorted(PKG.rglob("*.py")):
        mod = ".".join(f.relative_to(PKG.parent).with_suffix("").parts)
        mod = mod.removesuffix(".__init__")
        for node in ast.walk(ast.parse(f.read_text())):
            if (
                isinstance(node, ast.ImportFrom)
                and node.module
                and node.module.startswith("livedance.")
            ):
                yield mod, node.module
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("livedance."):
                        yield mod, a.name


def _pkg(mod: str) -> str:
    return mod.split(".")[1] if "." in mod else mod


def test_every_package_has_a_rank():
    pkgs = {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    pkgs |= {p.stem for p in PKG.glob("*.py") if p.stem != "__init__"}
    assert pkgs <= set(RANK), sorted(pkgs - set(RANK))


def test_imports_run_down_the_data_flow():
    bad = []
    for mod, target in _imports():
        a, b = _pkg(mod), _pkg(target)
        if a == b:
            continue
        # Same rank: only the output siblings (osc, render, record, control) may use one
        # another, one way (the cycle test below).
        if RANK[b] > RANK[a] or (RANK[b] == RANK[a] and RANK[a] != 6):
            bad.append(f"{mod} imports {target}")
        if b in ("train", "eval", "bench") and a not in ("train", "eval", "bench", "cli"):
            bad.append(f"{mod} (run time) imports {target}")
    assert not bad, "\n".join(bad)


def test_no_two_packages_import_each_other():
    edges = defaultdict(set)
    for mod, target in _imports():
        a, b = _pkg(mod), _pkg(target)
        if a != b:
            edges[a].add(b)
    cycles = sorted(f"{a} <-> {b}" for a in edges for b in edges[a] if a in edges.get(b, ()))
    assert not cycles, cycles


# The modules whose import loads torch: the only ones imported inside functions, so the
# live engine and the CLI start without it.
TORCH_MODULES = {"livedance.model.export", "livedance.model.fact", "livedance.train.loop"}


def test_function_local_imports_are_for_torch_only():
    """The import graph is at the top of each module, where it can be read; a function
    imports a livedance module only where that module loads torch."""
    hidden = []
    for f in sorted(PKG.rglob("*.py")):
        tree = ast.parse(f.read_text())
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if (
                    isinstance(node, ast.ImportFrom)
                    and node.module
                    and node.module.startswith("livedance")
                    and node.module not in TORCH_MODULES
                ):
                    hidden.append(f"{f.relative_to(PKG.parent)}:{node.lineno} {node.module}")
    assert not hidden, "\n".join(hidden)


def test_the_cli_starts_without_torch_or_device_libraries():
    import subprocess
    import sys

    heavy = ["torch", "onnxruntime", "moderngl", "glfw", "sounddevice", "jack", "rtmidi"]
    code = f"import sys, livedance.cli; print(','.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
