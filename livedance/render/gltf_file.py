"""Reading an avatar file within bounds: the GLB/glTF container, its JSON's counts and
types checked before anything is parsed, and its buffers read only from inside the
avatar's own folder.

An avatar is a file a stranger can hand a VJ, so nothing in it decides what is opened or
how much is read: a buffer or image is embedded (GLB chunk, `data:` URI) or a plain
relative path that resolves, symlinks followed, to a regular file inside the folder the
avatar sits in (no absolute path, no `..`, no URL scheme, no device or `/proc` file), and
its size is checked against the limits before it is read. What the file declares is
counted first (accessors, nodes, meshes, images, ...) so that a crafted file costs
milliseconds, not minutes, before it is refused; pygltflib then parses the checked JSON
(its warnings are caught: what is wrong is said here, in livedance's words). Every
refusal is an InputError naming the file and what is wrong.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import stat
import struct
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import unquote

from livedance.errors import InputError

MAX_FILE_BYTES = 128 * 1024 * 1024  # the file and every buffer it reads, together
MAX_JSON_BYTES = 16 * 1024 * 1024
# How many of each a character may declare: a detailed VRM has a few hundred nodes and
# accessors; these leave room for ten times that and bound the parsing to well under 2 s.
MAX_COUNTS = {
    "accessors": 8192,
    "bufferViews": 8192,
    "buffers": 64,
    "nodes": 4096,
    "meshes": 1024,
    "materials": 1024,
    "textures": 512,
    "images": 512,
    "samplers": 512,
    "skins": 256,
    "animations": 256,
    "scenes": 64,
    "cameras": 256,
}
MAX_PRIMITIVES = 4096  # over all meshes
MAX_JSON_DEPTH = 64
_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942


@dataclass
class GltfFile:
    """A checked avatar file: pygltflib's document and each buffer's bytes."""

    path: Path
    gltf: Any  # pygltflib.GLTF2
    buffers: list[bytes]

    def view(self, index: int) -> tuple[bytes, int, int]:
        """Buffer view `index` as (its buffer's bytes, start, end); InputError when the
        view or its buffer is missing or runs past the buffer's end."""
        g, path = self.gltf, self.path
        try:
            bv = g.bufferViews[index]
            buf = self.buffers[bv.buffer]
        except (IndexError, TypeError):
            raise InputError(f"{path}: buffer view {index} is missing or damaged") from None
        start = bv.byteOffset or 0
        end = start + (bv.byteLength or 0)
        if not (isinstance(start, int) and isinstance(end, int)) or start < 0 or end > len(buf):
            raise InputError(f"{path}: buffer view {index} runs past the end of its buffer")
        return buf, start, end


def read_gltf(path: Path) -> GltfFile:
    """Read `path` (GLB, VRM or glTF JSON) within the limits above; InputError otherwise."""
    path = Path(path)
    size = _regular_size(path, path)
    if size > MAX_FILE_BYTES:
        raise InputError(
            f"{path}: {size / 2**20:.0f} MB is too big for an avatar "
            f"(at most {MAX_FILE_BYTES // 2**20} MB)"
        )
    with open(path, "rb") as f:
        data = f.read(size + 1)
    if data[:4] == _GLB_MAGIC:
        text, chunk = _glb_chunks(path, data)
    elif data.lstrip()[:1] == b"{":
        if len(data) > MAX_JSON_BYTES:
            raise InputError(
                f"{path}: {len(data) / 2**20:.1f} MB of glTF JSON, more than an avatar may "
                f"have ({MAX_JSON_BYTES // 2**20} MB)"
            )
        text, chunk = data, None
    else:
        raise InputError(f"{path}: not a glTF file (neither GLB nor glTF JSON)")
    doc = _json(path, text)
    _check_counts(path, doc)
    folder = path.resolve().parent
    for i, im in enumerate(doc.get("images") or []):
        uri = im.get("uri")
        if uri is not None and not _is_data_uri(uri):
            _confined(path, folder, uri, f"image {i}")  # refused here; never read (unused)
    buffers = _buffers(path, folder, doc, chunk, size)
    import pygltflib

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            g = pygltflib.GLTF2.from_json(json.dumps(doc), infer_missing=True)
        except Exception as exc:  # noqa: BLE001 - whatever a field of the wrong kind raises
            raise InputError(f"{path}: not a readable glTF file ({_why(exc)})") from None
    if caught:  # pygltflib's own complaint, said as ours
        raise InputError(f"{path}: a damaged glTF ({caught[0].message})")
    return GltfFile(path, g, buffers)


def _why(exc: Exception) -> str:
    s = str(exc)
    return f"{type(exc).__name__}: {s[:200]}" if s else type(exc).__name__


def _regular_size(path: Path, what: Path) -> int:
    try:
        st = os.stat(path)
    except OSError as exc:
        raise InputError(f"{what}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what}: not a regular file")
    return st.st_size


def _glb_chunks(path: Path, data: bytes) -> tuple[bytes, bytes | None]:
    """The JSON chunk and the BIN chunk (or None) of a GLB container."""
    if len(data) < 20:
        raise InputError(f"{path}: a GLB file cut short ({len(data)} bytes)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise InputError(f"{path}: GLB version {version}; only glTF 2.0 is read")
    if length > len(data):
        raise InputError(f"{path}: the GLB header says {length} bytes; the file has {len(data)}")
    text = None
    chunk = None
    at = 12
    while at + 8 <= length:
        n, kind = struct.unpack_from("<II", data, at)
        at += 8
        if at + n > length:
            raise InputError(f"{path}: a GLB chunk runs past the end of the file")
        if kind == _CHUNK_JSON and text is None:
            if n > MAX_JSON_BYTES:
                raise InputError(
                    f"{path}: {n / 2**20:.1f} MB of glTF JSON, more than an avatar may have "
                    f"({MAX_JSON_BYTES // 2**20} MB)"
                )
            text = data[at : at + n]
        elif kind == _CHUNK_BIN and chunk is None:
            chunk = data[at : at + n]
        at += n  # other chunk kinds (extensions) are skipped
    if text is None:
        raise InputError(f"{path}: a GLB file without its JSON chunk")
    return text, chunk


def _json(path: Path, text: bytes) -> dict:
    try:
        doc = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise InputError(f"{path}: the glTF JSON does not parse ({_why(exc)})") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: the glTF JSON is not an object")
    if _depth(doc) > MAX_JSON_DEPTH:
        raise InputError(f"{path}: the glTF JSON nests deeper than {MAX_JSON_DEPTH} levels")
    return doc


def _depth(x: Any) -> int:
    """How deep `x` nests (iterative: a crafted file cannot exhaust the stack)."""
    deepest = 0
    todo = [(x, 1)]
    while todo:
        v, d = todo.pop()
        deepest = max(deepest, d)
        if d > MAX_JSON_DEPTH:
            break
        if isinstance(v, dict):
            todo.extend((c, d + 1) for c in v.values())
        elif isinstance(v, list):
            todo.extend((c, d + 1) for c in v)
    return deepest


def _check_counts(path: Path, doc: dict) -> None:
    for key, most in MAX_COUNTS.items():
        items = doc.get(key)
        if items is None:
            continue
        if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
            raise InputError(f"{path}: glTF field {key!r} is not a list of objects")
        if len(items) > most:
            raise InputError(f"{path}: {len(items)} {key}, more than an avatar may have ({most})")
    prims = 0
    for i, mesh in enumerate(doc.get("meshes") or []):
        p = mesh.get("primitives")
        if not isinstance(p, list) or not all(isinstance(x, dict) for x in p):
            raise InputError(f"{path}: mesh {i}'s primitives are not a list of objects")
        prims += len(p)
    if prims > MAX_PRIMITIVES:
        raise InputError(
            f"{path}: {prims} mesh primitives, more than an avatar may have ({MAX_PRIMITIVES})"
        )


def _is_data_uri(uri: Any) -> bool:
    return isinstance(uri, str) and uri.startswith("data:")


def _confined(path: Path, folder: Path, uri: Any, what: str) -> Path:
    """The file a relative `uri` names inside `folder` (the avatar's own); InputError
    for anything else: an absolute path, `..`, a URL, a link out, a non-regular file."""
    if not isinstance(uri, str) or not uri:
        raise InputError(f"{path}: {what}: its uri is not a file name")
    name = unquote(uri)
    refuse = f"{path}: {what}: uri {uri[:120]!r} "
    if "\\" in name or "\0" in name:
        raise InputError(refuse + "is not a plain relative path")
    if ":" in name.split("/", 1)[0]:  # a scheme (http:, file:) or a drive
        raise InputError(refuse + "is a URL; an avatar's files sit beside it")
    if name.startswith("/") or Path(name).is_absolute():
        raise InputError(refuse + "is an absolute path; an avatar's files sit beside it")
    if ".." in Path(name).parts:
        raise InputError(refuse + "leaves the avatar's folder ('..')")
    target = (folder / name).resolve()
    if target != folder and folder not in target.parents:
        raise InputError(refuse + "links outside the avatar's folder")
    return target


def _buffers(
    path: Path, folder: Path, doc: dict, chunk: bytes | None, file_size: int
) -> list[bytes]:
    out: list[bytes] = []
    total = file_size
    for i, b in enumerate(doc.get("buffers") or []):
        what = f"buffer {i}"
        n = b.get("byteLength")
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise InputError(f"{path}: {what}: byteLength {n!r} is not a byte count")
        uri = b.get("uri")
        if uri is None:
            if i != 0 or chunk is None:
                raise InputError(f"{path}: {what} has no data (no uri, no GLB binary chunk)")
            data = chunk
        elif _is_data_uri(uri):
            head, _, body = uri.partition(",")
            if not head.endswith(";base64"):
                raise InputError(f"{path}: {what}: a data uri that is not base64")
            try:
                data = base64.b64decode(body, validate=True)
            except (binascii.Error, ValueError):
                raise InputError(f"{path}: {what}: its data uri is not valid base64") from None
        else:
            target = _confined(path, folder, uri, what)
            have = _regular_size(target, Path(f"{path}: {what}: {uri[:120]}"))
            if have < n:
                raise InputError(f"{path}: {what}: {uri} has {have} bytes; it declares {n}")
            total += n
            if total > MAX_FILE_BYTES:
                raise InputError(
                    f"{path}: its buffers come to more than an avatar may read "
                    f"({MAX_FILE_BYTES // 2**20} MB)"
                )
            with open(target, "rb") as f:
                data = f.read(n)
        if len(data) < n:
            raise InputError(f"{path}: {what} holds {len(data)} bytes; it declares {n}")
        out.append(data[:n])
    return out
