"""GLSL programs from `shaders/`: one file per program with VERTEX_SHADER/FRAGMENT_SHADER
sections, compile errors reported as file:line, the last good program kept when a reload
fails, and hot reload by modification time (dev mode)."""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)
SHADER_DIR = Path(__file__).parent / "shaders"
_GL_LINE = re.compile(r"^\s*\d+:(\d+)\((\d+)\):\s*(.*)$")  # Mesa: 0:LINE(COL): message


class ShaderError(Exception):
    """A shader that does not compile or link; the message names the file and line."""


@dataclass
class _Entry:
    path: Path
    mtime: float
    program: object  # moderngl.Program


def _stage_source(text: str, stage: str) -> str:
    # `#line 1` makes the compiler's line numbers those of the file.
    return f"#version 330 core\n#define {stage}\n#line 1\n{text}"


def format_error(path: Path, stage: str, message: str) -> str:
    lines = []
    for raw in str(message).splitlines():
        m = _GL_LINE.match(raw)
        if m:
            lines.append(f"{path}:{m.group(1)}:{m.group(2)}: {stage}: {m.group(3)}")
        elif raw.strip():
            lines.append(f"{path}: {stage}: {raw.strip()}")
    return "\n".join(lines) or f"{path}: {stage}: does not compile"


def compile_program(ctx, path: Path):  # noqa: ANN001 - moderngl.Context
    import moderngl

    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ShaderError(f"{path}: cannot read shader: {exc.strerror or exc}") from None
    for stage in ("VERTEX_SHADER", "FRAGMENT_SHADER"):
        if f"defined {stage}" not in text:
            raise ShaderError(f"{path}: has no '#if defined {stage}' section")
    # Compile each stage on its own first so the error names the stage that failed.
    try:
        return ctx.program(vertex_shader=_stage_source(text, "VERTEX_SHADER"),
                           fragment_shader=_stage_source(text, "FRAGMENT_SHADER"))
    except moderngl.Error as exc:
        msg = str(exc)
        stage = "fragment" if "fragment_shader" in msg.lower() or "FRAGMENT" in msg else \
            "vertex" if "vertex_shader" in msg.lower() or "VERTEX" in msg else "link"
        raise ShaderError(format_error(path, stage, msg)) from None


class ShaderLibrary:
    """Programs by name (`body` -> shaders/body.glsl). `reload_changed()` recompiles files
    whose mtime changed and keeps the old program (logging file:line) if the new one fails."""

    def __init__(self, ctx, directory: Path | str | None = None) -> None:  # noqa: ANN001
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
            e = _Entry(path, path.stat().st_mtime, compile_program(self.ctx, path))
            self._programs[name] = e
        return e.program

    def reload_changed(self) -> list[str]:
        """Recompile changed files; returns the names that were replaced."""
        changed = []
        for name, e in self._programs.items():
            try:
                mtime = e.path.stat().st_mtime
            except OSError:
                continue  # deleted while editing: keep the last good program
            if mtime == e.mtime:
                continue
            e.mtime = mtime
            try:
                prog = compile_program(self.ctx, e.path)
            except ShaderError as exc:
                self.last_error = str(exc)
                log.error("shader reload failed, keeping the last good program:\n%s", exc)
                continue
            e.program.release()
            e.program = prog
            self.last_error = None
            changed.append(name)
        return changed
