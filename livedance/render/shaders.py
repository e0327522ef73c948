"""GLSL programs from `shaders/`: one file per program with VERTEX_SHADER/FRAGMENT_SHADER
sections and `#include "x.glsl"` of shared code, compile errors reported as file:line (of
the included file where the error is there), the last good program kept when a reload
fails, and hot reload by modification time of the file or what it includes (dev mode)."""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)
SHADER_DIR = Path(__file__).parent / "shaders"
_GL_LINE = re.compile(r"^\s*(\d+):(\d+)\((\d+)\):\s*(.*)$")  # Mesa: SRC:LINE(COL): message
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$')


class ShaderError(Exception):
    """A shader that does not compile or link; the message names the file and line."""


@dataclass
class _Entry:
    path: Path
    mtimes: dict  # every file the program is built from -> its mtime
    program: Any  # moderngl.Program


def expand_includes(text: str, path: Path, stage: str = "") -> tuple[str, list[Path]]:
    """Inline `#include "file.glsl"` (one level, relative to the file) for one stage.
    `#line N S` directives keep the compiler's line numbers those of each file (S indexes
    the returned file list, so errors can name the included file). An include inside the
    other stage's section becomes a blank line: the preprocessor skips that section, and
    would skip the `#line` directives with it."""
    files = [path]
    out = []
    depth, section = 0, ""
    for n, line in enumerate(text.splitlines(), start=1):
        t = line.strip()
        if t.startswith(("#if", "#ifdef", "#ifndef")):
            depth += 1
            if depth == 1 and "VERTEX_SHADER" in t:
                section = "VERTEX_SHADER"
        elif t.startswith("#elif") and depth == 1 and "FRAGMENT_SHADER" in t:
            section = "FRAGMENT_SHADER"
        elif t.startswith("#endif"):
            depth -= 1
            if depth == 0:
                section = ""
        m = _INCLUDE.match(line)
        if not m:
            out.append(line)
            continue
        if stage and section and section != stage:
            out.append("")
            continue
        inc = path.parent / m.group(1)
        try:
            body = inc.read_text()
        except OSError as exc:
            raise ShaderError(
                f"{path}:{n}: cannot include {m.group(1)!r}: {exc.strerror or exc}"
            ) from None
        files.append(inc)
        out += [f"#line 1 {len(files) - 1}", *body.splitlines(), f"#line {n + 1} 0"]
    return "\n".join(out) + "\n", files


def _stage_source(text: str, stage: str) -> str:
    # `#line 1 0` makes the compiler's line numbers those of the file.
    return f"#version 330 core\n#define {stage}\n#line 1 0\n{text}"


def format_error(files, stage: str, message: str) -> str:
    files = files if isinstance(files, list) else [Path(files)]
    lines = []
    for raw in str(message).splitlines():
        m = _GL_LINE.match(raw)
        if m:
            src = int(m.group(1))
            where = files[src] if src < len(files) else files[0]
            lines.append(f"{where}:{m.group(2)}:{m.group(3)}: {stage}: {m.group(4)}")
        elif raw.strip():
            lines.append(f"{files[0]}: {stage}: {raw.strip()}")
    return "\n".join(lines) or f"{files[0]}: {stage}: does not compile"


def compile_program(ctx, path: Path):  # moderngl.Context
    """(program, the files it was built from)."""
    import moderngl

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ShaderError(f"{path}: cannot read shader: {exc.strerror or exc}") from None
    for stage in ("VERTEX_SHADER", "FRAGMENT_SHADER"):
        if f"defined {stage}" not in text:
            raise ShaderError(f"{path}: has no '#if defined {stage}' section")
    vert, files_v = expand_includes(text, path, "VERTEX_SHADER")
    frag, files_f = expand_includes(text, path, "FRAGMENT_SHADER")
    files = files_v + [f for f in files_f if f not in files_v]
    try:
        prog = ctx.program(
            vertex_shader=_stage_source(vert, "VERTEX_SHADER"),
            fragment_shader=_stage_source(frag, "FRAGMENT_SHADER"),
        )
    except moderngl.Error as exc:
        msg = str(exc)
        stage = (
            "fragment"
            if "fragment_shader" in msg.lower() or "FRAGMENT" in msg
            else "vertex"
            if "vertex_shader" in msg.lower() or "VERTEX" in msg
            else "link"
        )
        raise ShaderError(
            format_error(files_f if stage == "fragment" else files_v, stage, msg)
        ) from None
    return prog, files


def _mtimes(files: list[Path]) -> dict[Path, float | None]:
    out: dict[Path, float | None] = {}
    for f in files:
        try:
            out[f] = f.stat().st_mtime
        except OSError:
            out[f] = None
    return out


class ShaderLibrary:
    """Programs by name (`body` -> shaders/body.glsl). `reload_changed()` recompiles files
    whose mtime changed and keeps the old program (logging file:line) if the new one fails."""

    def __init__(self, ctx, directory: Path | str | None = None) -> None:
        self.ctx = ctx
        self.directory = Path(directory) if directory else SHADER_DIR
        self._programs: dict[str, _Entry] = {}
        self.last_error: str | None = None

    def get(self, name: str):
        e = self._programs.get(name)
        if e is None:
            path = self.directory / f"{name}.glsl"
            if not path.is_file():
                raise ShaderError(f"{path}: shader file not found")
            prog, files = compile_program(self.ctx, path)
            e = _Entry(path, _mtimes(files), prog)
            self._programs[name] = e
        return e.program

    def reload_changed(self) -> list[str]:
        """Recompile changed files; returns the names that were replaced."""
        changed = []
        for name, e in self._programs.items():
            now = _mtimes(list(e.mtimes))
            if now == e.mtimes or now.get(e.path) is None:
                continue  # unchanged, or deleted while editing: keep the last good program
            e.mtimes = now
            try:
                prog, files = compile_program(self.ctx, e.path)
            except ShaderError as exc:
                self.last_error = str(exc)
                log.error("shader reload failed, keeping the last good program:\n%s", exc)
                continue
            e.program.release()
            e.program = prog
            e.mtimes = _mtimes(files)
            self.last_error = None
            changed.append(name)
        return changed
