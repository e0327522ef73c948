"""The bounded avatar reader (render/gltf_file.py), as an attacker and a careless user try
it: crafted glTF/GLB/VRM files whose buffers and images point outside the avatar's folder,
that declare more than an avatar has, or whose fields are of the wrong kind. Each must be
refused with an InputError (exit 3 from the CLI) within 2 s and 300 MB, with no file
outside the folder opened (an audit hook watches every open)."""

from __future__ import annotations

import base64
import json
import os
import struct
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import pygltflib
import pytest

from livedance.errors import InputError
from livedance.render import avatar as av
from livedance.render.gltf_file import MAX_COUNTS, read_gltf

MALE = av.DATA_DIR / "human-male.glb"

_opened: list[str] | None = None


def _audit(event: str, args: tuple) -> None:
    if _opened is not None and event == "open" and isinstance(args[0], (str, bytes, Path)):
        _opened.append(os.fsdecode(args[0]))


sys.addaudithook(_audit)  # (cannot be removed; it records only while a list is set)


def _split(folder: Path) -> tuple[dict, bytes]:
    """The male mannequin as glTF JSON (a dict) and its buffer's bytes."""
    g = pygltflib.GLTF2().load(str(MALE))
    blob = g.binary_blob()
    doc = json.loads(g.gltf_to_json())
    doc["buffers"] = [{"byteLength": len(blob), "uri": "body.bin"}]
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "body.bin").write_bytes(blob)
    return doc, blob


def _write(folder: Path, doc: dict, name: str = "evil.gltf") -> Path:
    p = folder / name
    p.write_text(json.dumps(doc))
    return p


def _glb(doc: dict, blob: bytes | None) -> bytes:
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    if blob is not None:
        blob = blob + b"\0" * (-len(blob) % 4)
        body += struct.pack("<II", len(blob), 0x004E4942) + blob
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _refused(path: Path, match: str) -> None:
    """`path` refused with a message matching `match`, fast, small, opening nothing
    outside its folder."""
    global _opened
    folder = path.resolve().parent
    _opened = []
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(InputError, match=match):
            av.load_avatar(path)
    finally:
        took = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        opened, _opened = _opened, None
    assert took < 2.0, f"{path.name}: {took:.2f} s to refuse"
    assert peak < 300 * 2**20, f"{path.name}: {peak / 2**20:.0f} MB to refuse"
    outside = [o for o in opened if folder not in Path(o).resolve().parents]
    assert not outside, f"{path.name}: opened {outside}"


def test_a_valid_gltf_with_its_buffer_beside_it_loads(tmp_path):
    doc, _ = _split(tmp_path / "ok")
    a = av.load_avatar(_write(tmp_path / "ok", doc, "ok.gltf"))
    assert a.triangles > 1000 and not a.missing[:3]


@pytest.mark.parametrize(
    "uri, match",
    [
        ("../../../../etc/shadow", "leaves the avatar's folder"),
        ("/etc/passwd", "absolute path"),
        ("/proc/self/environ", "absolute path"),
        ("file:///etc/passwd", "URL"),
        ("http://example.com/body.bin", "URL"),
        ("%2e%2e/%2e%2e/etc/passwd", "leaves the avatar's folder"),
        ("sub/../../secret.bin", "leaves the avatar's folder"),
        ("..\\secret.bin", "not a plain relative path"),
        ("C:/Windows/secret.bin", "URL"),
        ("", "not a file name"),
    ],
)
def test_a_buffer_outside_the_folder_is_refused_unread(tmp_path, uri, match):
    doc, blob = _split(tmp_path / "av")
    (tmp_path / "secret.bin").write_bytes(blob)  # valid data: refused for where it is
    doc["buffers"][0]["uri"] = uri
    _refused(_write(tmp_path / "av", doc), match)


def test_a_valid_buffer_elsewhere_by_absolute_path_or_link_is_refused(tmp_path):
    doc, blob = _split(tmp_path / "av")
    (tmp_path / "elsewhere").mkdir()
    secret = tmp_path / "elsewhere" / "secret.bin"
    secret.write_bytes(blob)
    doc["buffers"][0]["uri"] = str(secret)
    _refused(_write(tmp_path / "av", doc, "abs.gltf"), "absolute path")
    (tmp_path / "av" / "link.bin").symlink_to(secret)
    doc["buffers"][0]["uri"] = "link.bin"
    _refused(_write(tmp_path / "av", doc, "link.gltf"), "links outside")
    (tmp_path / "av" / "dirlink").symlink_to(tmp_path / "elsewhere")
    doc["buffers"][0]["uri"] = "dirlink/secret.bin"
    _refused(_write(tmp_path / "av", doc, "dirlink.gltf"), "links outside")


def test_an_image_outside_the_folder_is_refused(tmp_path):
    doc, _ = _split(tmp_path / "av")
    doc["images"] = [{"uri": "../../../etc/passwd"}]
    _refused(_write(tmp_path / "av", doc), "image 0.*leaves the avatar's folder")


def test_a_glb_with_an_external_buffer_is_confined_too(tmp_path):
    doc, blob = _split(tmp_path / "av")
    doc["buffers"] = [{"byteLength": len(blob)}, {"byteLength": 4, "uri": "/etc/passwd"}]
    p = tmp_path / "av" / "evil.vrm"
    p.write_bytes(_glb(doc, blob))
    _refused(p, "absolute path")


def test_a_huge_buffer_is_refused_by_its_size_before_it_is_read(tmp_path):
    doc, _ = _split(tmp_path / "av")
    big = tmp_path / "av" / "huge.bin"
    with open(big, "wb") as f:  # sparse: 1 GB on paper, nothing on disk
        f.truncate(2**30)
    doc["buffers"] = [{"byteLength": 2**30, "uri": "huge.bin"}]
    _refused(_write(tmp_path / "av", doc), "more than an avatar may read")
    doc["buffers"] = [{"byteLength": 2**30 + 1, "uri": "body.bin"}]
    _refused(_write(tmp_path / "av", doc), "declares")


@pytest.mark.parametrize("key", ["accessors", "nodes", "bufferViews", "meshes", "images"])
def test_too_many_of_anything_is_refused_before_parsing(tmp_path, key):
    doc, _ = _split(tmp_path / "av")
    doc[key] = [{} for _ in range(max(MAX_COUNTS[key] + 1, 20_000 if key == "accessors" else 0))]
    _refused(_write(tmp_path / "av", doc), f"{key}, more than an avatar may have")


def test_a_hundred_thousand_accessors_are_refused_fast(tmp_path):
    doc, _ = _split(tmp_path / "av")
    doc["accessors"] = [{"count": 1}] * 100_000
    _refused(_write(tmp_path / "av", doc), "100000 accessors")


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda d: d.update(accessors={"0": {}}), "'accessors' is not a list of objects"),
        (lambda d: d.update(nodes=[1, 2, 3]), "'nodes' is not a list of objects"),
        (lambda d: d["buffers"][0].update(byteLength=-1), "not a byte count"),
        (lambda d: d["buffers"][0].update(byteLength="12"), "not a byte count"),
        (lambda d: d["buffers"][0].update(uri=12), "not a file name"),
        (lambda d: d["buffers"][0].update(uri="data:;base64,@@@"), "not valid base64"),
        (lambda d: d["buffers"][0].update(uri="data:text/plain,abc"), "not base64"),
        (lambda d: d["buffers"][0].pop("uri"), "has no data"),
        (lambda d: d["meshes"][0].update(primitives={"a": 1}), "primitives are not a list"),
        (lambda d: d["accessors"][0].update(count=-5), "not a count"),
        (lambda d: d["accessors"][0].update(count=10**12), "not a count"),
        (lambda d: d["accessors"][0].update(bufferView=999), "buffer view 999"),
        (lambda d: d["bufferViews"][0].update(byteOffset=2**40), "runs past"),
        (lambda d: d["bufferViews"][0].update(byteStride=1), "byte stride"),
        (lambda d: d["nodes"][0].update(children=[0]), "not a tree"),
        (lambda d: d["accessors"][0].update(componentType=1), "damaged"),
        (lambda d: d.update(extras={"a": [[[{"b": [1, 2]}]]]}), None),
    ],
)
def test_fields_of_the_wrong_kind_are_named(tmp_path, change, match):
    doc, _ = _split(tmp_path / "av")
    change(doc)
    p = _write(tmp_path / "av", doc)
    if match is None:  # harmless extras: still loads
        assert av.load_avatar(p).triangles > 1000
    else:
        _refused(p, match)


def test_deep_json_is_refused(tmp_path):
    doc, _ = _split(tmp_path / "av")
    deep: list = []
    for _ in range(200):
        deep = [deep]
    doc["extras"] = deep
    _refused(_write(tmp_path / "av", doc), "nests deeper")


@pytest.mark.parametrize(
    "data, match",
    [
        (b"glTF" + struct.pack("<II", 2, 10**9) + b"\0" * 16, "the GLB header says"),
        (b"glTF" + struct.pack("<II", 1, 40) + b"\0" * 32, "GLB version 1"),
        (b"glTF\x02\0\0\0", "cut short"),
        (
            b"glTF" + struct.pack("<II", 2, 24) + struct.pack("<II", 99, 0x4E4F534A) + b"{}  ",
            "runs past",
        ),
        (b"glTF" + struct.pack("<II", 2, 20) + struct.pack("<II", 0, 0x004E4942), "JSON chunk"),
        (
            b"glTF" + struct.pack("<II", 2, 24) + struct.pack("<II", 4, 0x4E4F534A) + b"[1] ",
            "not an object",
        ),
        (b"\xff\xfe{not json", "not a glTF file"),
        (b"{ not json", "does not parse"),
    ],
)
def test_damaged_containers_are_named(tmp_path, data, match):
    p = tmp_path / "bad.glb"
    p.write_bytes(data)
    _refused(p, match)


def test_a_fifo_or_a_device_is_not_read(tmp_path):
    doc, _ = _split(tmp_path / "av")
    os.mkfifo(tmp_path / "av" / "pipe.bin")  # opening it for reading would block forever
    doc["buffers"][0]["uri"] = "pipe.bin"
    _refused(_write(tmp_path / "av", doc), "not a regular file")
    with pytest.raises(InputError, match="not a regular file"):
        read_gltf(Path("/dev/zero"))


def test_a_data_uri_buffer_loads(tmp_path):
    doc, blob = _split(tmp_path / "av")
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(
        blob
    ).decode("ascii")
    (tmp_path / "av" / "body.bin").unlink()
    assert av.load_avatar(_write(tmp_path / "av", doc)).triangles > 1000


def test_the_cli_refuses_an_avatar_that_reads_outside_its_folder(tmp_path):
    doc, _ = _split(tmp_path / "av")
    doc["buffers"][0]["uri"] = "../../../../etc/passwd"
    p = _write(tmp_path / "av", doc)
    r = subprocess.run(
        [sys.executable, "-m", "livedance", "info", str(p)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 3, r.stderr
    assert "leaves the avatar's folder" in r.stderr
    assert "Traceback" not in r.stderr and "Warning" not in r.stderr
