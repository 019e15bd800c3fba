"""The PLY part of batch's mesh check (`meshcheck`): the header read and its counts checked
against the file's size before anything past it is read, then the records (`meshplyrecords`)."""

from __future__ import annotations

import numpy as np

from .base import MeshFileError
from .plyrecords import AsciiPly, BinaryPly, Element

__all__ = ["check_ply"]

# A PLY header longer than this is not one.
MAX_HEADER = 1 << 20
# Blender holds counts in 32-bit ints.
MAX_COUNT = 2**31 - 1

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
              "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
              "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
              "float64": "f8"}
_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


def _read_header(f, size: int) -> tuple[str | None, list[Element], int]:
    """(byte order or None for ascii, the elements, the header's length in bytes)."""
    head = f.read(min(size, MAX_HEADER))
    if not head.startswith(b"ply"):
        raise MeshFileError("not a PLY file (it does not start with 'ply')")
    end = head.find(b"end_header")
    if end < 0:
        raise MeshFileError(f"no end_header in the first {len(head)} bytes: not a PLY header, "
                            "or it is cut off")
    newline = head.find(b"\n", end)
    if newline < 0:
        raise MeshFileError("the file ends right after end_header")
    text = head[:end].decode("ascii", errors="replace")
    order, elements = "?", []
    for number, line in enumerate(text.splitlines()[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        where = f"header line {number} ({line.strip()!r})"
        if words[0] == "format":
            if len(words) < 2 or words[1] not in _FORMATS:
                raise MeshFileError(f"{where}: expected format ascii, binary_little_endian or "
                                    "binary_big_endian")
            order = _FORMATS[words[1]]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise MeshFileError(f"{where}: expected 'element NAME COUNT'")
            count = int(words[2])
            if count > MAX_COUNT:
                raise MeshFileError(f"{where}: {count} is more than the {MAX_COUNT} records "
                                    "Blender can hold")
            elements.append(Element(words[1], count))
        elif words[0] == "property":
            if not elements:
                raise MeshFileError(f"{where}: a property before any element")
            element = elements[-1]
            if len(words) == 5 and words[1] == "list" and words[2] in _PLY_TYPES \
                    and words[3] in _PLY_TYPES:
                element.lists.append((words[4], _PLY_TYPES[words[2]], _PLY_TYPES[words[3]]))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                element.scalars.append((words[2], _PLY_TYPES[words[1]]))
            else:
                raise MeshFileError(f"{where}: expected 'property TYPE NAME' or 'property list "
                                    "TYPE TYPE NAME' with PLY types")
            element.order.append(words[-1])
        else:
            raise MeshFileError(f"{where}: not a PLY header line")
    if order == "?":
        raise MeshFileError("the header has no format line")
    return order, elements, newline + 1


def check_ply(f, size: int) -> None:
    order, elements, start = _read_header(f, size)
    # Before reading on: the least each record can take (binary: its scalars and its lists'
    # counts; ascii: one character and one separator per value).
    if order is None:
        least = sum(e.count * 2 * len(e.order) for e in elements) - 1
    else:
        least = sum(e.count * (sum(np.dtype(t).itemsize for _, t in e.scalars)
                               + sum(np.dtype(c).itemsize for _, c, _ in e.lists))
                    for e in elements)
    if least > size - start:
        counts = ", ".join(f"{e.count} {e.plural}" for e in elements)
        raise MeshFileError(f"the header declares {counts}: at least {least} bytes after the "
                            f"header, and the file has {size - start}: it is cut off or its "
                            "header is wrong")
    vertices = next((e.count for e in elements if e.name == "vertex"), 0)
    f.seek(start)
    if order is None:
        reader = AsciiPly(f, start, head_lines=_count_lines(f, start))
    else:
        reader = BinaryPly(f, start, order, size)
    for element in elements:
        reader.element(element, vertices)


def _count_lines(f, start: int) -> int:
    f.seek(0)
    lines = f.read(start).count(b"\n")
    f.seek(start)
    return lines
