"""Checking a ``.ply`` or ``.pcd`` point file against its own header before
Open3D reads it.

Open3D reads a binary file cut short, or one whose header declares more
points than it holds, as zeros or stale memory, with only a warning: a
confident grasp from points that are not there.  :func:`check_point_file`
parses the header (PLY: ``element vertex N`` and its properties; PCD:
``FIELDS``/``SIZE``/``COUNT``/``POINTS``/``DATA``), checks that the data
after it holds every declared point (the bytes of a binary body, the
compressed block of ``binary_compressed``, the rows of an ASCII body) and
returns the declared number of points, which the reader then compares with
what it got.  A file that fails raises :class:`PointCloudError` saying it is
truncated or corrupt, with the numbers.

numpy-free and Open3D-free: the header is read with plain Python.
"""

from __future__ import annotations

import mmap
import struct
from dataclasses import dataclass, field
from pathlib import Path

from egrasp_drake.estimation.errors import PointCloudError

__all__ = ["PlyElement", "check_point_file", "read_ply_header", "read_pcd_header"]

#: Header bytes read before giving up on finding its end.
MAX_HEADER_BYTES = 1 << 16

_PLY_SIZES = {
    "char": 1,
    "int8": 1,
    "uchar": 1,
    "uint8": 1,
    "short": 2,
    "int16": 2,
    "ushort": 2,
    "uint16": 2,
    "int": 4,
    "int32": 4,
    "uint": 4,
    "uint32": 4,
    "float": 4,
    "float32": 4,
    "double": 8,
    "float64": 8,
}
_STRUCT = {1: "B", 2: "H", 4: "I"}


@dataclass
class PlyElement:
    """One ``element NAME COUNT`` of a PLY header with its properties: a
    scalar property is its type's size, a list property ``(count size, item size)``."""

    name: str
    count: int
    properties: list = field(default_factory=list)

    @property
    def row_size(self) -> int | None:
        """Bytes per row, or None when a list property makes it vary."""
        if any(isinstance(p, tuple) for p in self.properties):
            return None
        return sum(self.properties)


def _corrupt(label: str, why: str) -> PointCloudError:
    return PointCloudError(
        f"{label} cannot be read: the file is truncated or corrupt ({why}); re-export or re-copy it"
    )


def _header_lines(data, label: str, end: bytes) -> tuple[list[str], int]:
    """The header's lines up to and including the one starting with ``end``,
    and the offset of the first data byte."""
    lines, pos = [], 0
    while pos < min(len(data), MAX_HEADER_BYTES):
        nl = data.find(b"\n", pos, pos + MAX_HEADER_BYTES)
        if nl < 0:
            break
        line = bytes(data[pos:nl]).decode("ascii", "replace").strip()
        lines.append(line)
        pos = nl + 1
        if line.split(" ")[0] == end.decode():
            return lines, pos
    raise _corrupt(
        label,
        f"no complete header (no '{end.decode()}' line in its first "
        f"{min(len(data), MAX_HEADER_BYTES)} bytes)",
    )


def _int(text: str, label: str, what: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise _corrupt(label, f"header {what} {text!r} is not an integer") from None
    if n < 0:
        raise _corrupt(label, f"header {what} {n} is negative")
    return n


# -- PLY ---------------------------------------------------------------------------------
def read_ply_header(data, label: str) -> tuple[str, list[PlyElement], int]:
    """(format, elements, offset of the body) of a PLY file's bytes."""
    if bytes(data[:3]) != b"ply":
        raise _corrupt(label, "it does not start with 'ply'")
    lines, start = _header_lines(data, label, b"end_header")
    fmt, elements = None, []
    for line in lines[1:-1]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3:
            elements.append(
                PlyElement(words[1], _int(words[2], label, f"element {words[1]} count"))
            )
        elif words[0] == "property" and elements:
            if (
                words[1] == "list"
                and len(words) == 5
                and words[2] in _PLY_SIZES
                and words[3] in _PLY_SIZES
            ):
                elements[-1].properties.append((_PLY_SIZES[words[2]], _PLY_SIZES[words[3]]))
            elif len(words) == 3 and words[1] in _PLY_SIZES:
                elements[-1].properties.append(_PLY_SIZES[words[1]])
            else:
                raise _corrupt(label, f"header line {line!r} is not a PLY property")
        else:
            raise _corrupt(label, f"header line {line!r} is not PLY")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise _corrupt(label, f"unknown PLY format {fmt!r}")
    return fmt, elements, start


def _ply_binary_end(data, start: int, elements: list[PlyElement], fmt: str, label: str) -> int:
    """Offset just past the vertex element's data (walking variable rows before it)."""
    order = "<" if fmt == "binary_little_endian" else ">"
    pos = start
    for el in elements:
        if el.row_size is not None:
            pos += el.count * el.row_size
        else:
            for _ in range(el.count):
                for prop in el.properties:
                    if not isinstance(prop, tuple):
                        pos += prop
                        continue
                    n_size, item_size = prop
                    if pos + n_size > len(data):
                        return pos + n_size
                    (n,) = struct.unpack_from(order + _STRUCT[n_size], data, pos)
                    pos += n_size + n * item_size
        if el.name == "vertex":
            return pos
    return pos


def _check_ply(data, label: str) -> int:
    fmt, elements, start = read_ply_header(data, label)
    vertex = next((e for e in elements if e.name == "vertex"), None)
    if vertex is None:
        raise _corrupt(label, "its header declares no 'element vertex'")
    if fmt == "ascii":
        before = sum(e.count for e in elements[: elements.index(vertex)])
        _check_ascii_rows(
            data, start, before, vertex.count, len(vertex.properties), label, "vertices"
        )
        return vertex.count
    end = _ply_binary_end(data, start, elements, fmt, label)
    if end > len(data):
        raise _corrupt(
            label,
            f"its header declares {vertex.count} vertices, which need {end - start} bytes "
            f"after the header, but only {len(data) - start} bytes follow it",
        )
    return vertex.count


# -- PCD ---------------------------------------------------------------------------------
def read_pcd_header(data, label: str) -> tuple[dict[str, list[str]], int]:
    """(header fields -> their words, offset of the body) of a PCD file's bytes."""
    lines, start = _header_lines(data, label, b"DATA")
    fields = {}
    for line in lines:
        words = line.split()
        if words and not words[0].startswith("#"):
            fields[words[0].upper()] = words[1:]
    for key in ("FIELDS", "SIZE", "WIDTH", "HEIGHT", "DATA"):
        if not fields.get(key):
            raise _corrupt(label, f"its PCD header has no {key} line")
    return fields, start


def _check_pcd(data, label: str) -> int:
    fields, start = read_pcd_header(data, label)
    names = fields["FIELDS"]
    sizes = [_int(s, label, "SIZE") for s in fields["SIZE"]]
    counts = [_int(c, label, "COUNT") for c in fields.get("COUNT", ["1"] * len(names))]
    if not len(names) == len(sizes) == len(counts):
        raise _corrupt(
            label,
            f"its header has {len(names)} FIELDS but {len(sizes)} SIZE and {len(counts)} COUNT",
        )
    width, height = (
        _int(fields["WIDTH"][0], label, "WIDTH"),
        _int(fields["HEIGHT"][0], label, "HEIGHT"),
    )
    points = _int(fields.get("POINTS", [str(width * height)])[0], label, "POINTS")
    if points != width * height:
        raise _corrupt(
            label, f"its header declares POINTS {points} but WIDTH x HEIGHT = {width} x {height}"
        )
    row = sum(s * c for s, c in zip(sizes, counts, strict=True))
    kind = fields["DATA"][0].lower()
    body = len(data) - start
    if kind == "ascii":
        _check_ascii_rows(data, start, 0, points, sum(counts), label, "points")
    elif kind == "binary":
        if body < points * row:
            raise _corrupt(
                label,
                f"its header declares {points} points of {row} bytes ({points * row} bytes) "
                f"but only {body} bytes follow it",
            )
    elif kind == "binary_compressed":
        if body < 8:
            raise _corrupt(
                label, f"its compressed block has no size words ({body} bytes after the header)"
            )
        compressed, uncompressed = struct.unpack_from("<II", data, start)
        if uncompressed != points * row:
            raise _corrupt(
                label,
                f"its header declares {points} points of {row} bytes ({points * row} bytes) "
                f"but the compressed block holds {uncompressed} bytes",
            )
        if body - 8 < compressed:
            raise _corrupt(
                label, f"its compressed block is {compressed} bytes but only {body - 8} follow"
            )
    else:
        raise _corrupt(label, f"unknown PCD DATA kind {kind!r}")
    return points


# -- ASCII bodies ------------------------------------------------------------------------
def _check_ascii_rows(
    data, start: int, skip: int, rows: int, min_values: int, label: str, what: str
) -> None:
    """The body holds ``skip`` rows, then ``rows`` rows of at least ``min_values`` numbers each."""
    pos, seen = start, 0
    end = len(data)
    while seen < skip + rows and pos < end:
        nl = data.find(b"\n", pos)
        nl = end if nl < 0 else nl
        words = bytes(data[pos:nl]).split()
        pos = nl + 1
        if not words:
            continue
        if seen >= skip and len(words) < min_values:
            raise _corrupt(
                label,
                f"row {seen - skip + 1} of its {rows} {what} has {len(words)} values; "
                f"the header declares {min_values}",
            )
        seen += 1
    if seen < skip + rows:
        raise _corrupt(
            label, f"its header declares {rows} {what} but the file holds {max(seen - skip, 0)}"
        )


def check_point_file(path, label: str | None = None) -> int | None:
    """Check a ``.ply`` or ``.pcd`` file against its header (see the module
    docstring); returns the number of points it declares, or None for other
    suffixes (not checked).  Raises :class:`PointCloudError`."""
    p = Path(path)
    label = label or str(p)
    suffix = p.suffix.lower()
    if suffix not in (".ply", ".pcd"):
        return None
    with open(p, "rb") as f:
        if f.seek(0, 2) == 0:
            raise _corrupt(label, "it is empty (0 bytes)")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
            return _check_ply(data, label) if suffix == ".ply" else _check_pcd(data, label)
