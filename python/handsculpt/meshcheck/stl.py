"""The STL part of batch's mesh check (`meshcheck`): a binary STL must be 84 + 50 x its
triangle count bytes, read with np.frombuffer; an ascii one must end with `endsolid`, its
`vertex` lines read in 16 MiB blocks in whole-array operations (`meshtext`'s byte tables)."""

from __future__ import annotations

import struct

import numpy as np

from .base import CHUNK, FLOAT32_MAX, MeshFileError, numbers_of
from .text import END, SPACE, word_starts

__all__ = ["check_stl"]

# Bytes of an ascii STL read at a time (a block ends at its last newline).
_BYTES = 1 << 24

_TRIANGLE = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def check_stl(f, size: int) -> None:
    head = f.read(84)
    count = struct.unpack("<I", head[80:84])[0] if len(head) == 84 else None
    if count is not None and size == 84 + 50 * count:
        done = 0
        while done < count:
            n = min(CHUNK, count - done)
            rows = np.frombuffer(f.read(n * 50), _TRIANGLE)
            corners = rows["corners"].reshape(n, 9)
            bad = ~np.isfinite(corners).all(axis=1)
            if bad.any():
                k = int(np.argmax(bad))
                raise MeshFileError(f"triangle {done + k} (byte {84 + 50 * (done + k)}) has a "
                                    "corner that is not finite")
            done += n
        return
    if not head.lstrip().startswith(b"solid"):
        if count is None:
            raise MeshFileError(f"{size} bytes: too short for a binary STL (84 bytes of header)")
        raise MeshFileError(f"a binary STL of {count} triangles is {84 + 50 * count} bytes, "
                            f"this file {size}: it is cut off or its count is wrong")
    f.seek(0)
    number, rest, last = 0, b"", b""           # lines read, a line not yet ended, last keyword
    while True:
        block = f.read(_BYTES)
        data = rest + block
        if not block:
            if data:                            # the last line, which has no newline
                number, last = _ascii_block(data, number, last)
            break
        cut = data.rfind(b"\n") + 1
        rest = data[cut:]
        if cut:
            number, last = _ascii_block(data[:cut], number, last)
    if last != b"endsolid":
        raise MeshFileError("an ascii STL that does not end with 'endsolid': it is cut off")


def _ascii_block(data: bytes, number: int, last: bytes) -> tuple[int, bytes]:
    """Checks the `vertex X Y Z` lines of a block of whole lines in whole-array operations (line
    by line only to name a bad one); (lines read after it, the last line's keyword)."""
    b = np.frombuffer(data, np.uint8)
    ends = np.flatnonzero(b == 10) + 1
    if not len(ends) or ends[-1] != len(b):
        ends = np.append(ends, len(b))
    starts = np.concatenate(([0], ends[:-1]))
    solid = np.flatnonzero(~SPACE[b])
    if not len(solid):
        return number + len(starts), last
    first = solid[np.minimum(np.searchsorted(solid, starts), len(solid) - 1)]
    filled = first < ends                       # the line has a word: it starts at `first`
    padded = np.concatenate((b, np.zeros(8, np.uint8)))
    vertex = filled & END[padded[first + 6]]
    for k, c in enumerate(b"vertex"):
        vertex &= padded[first + k] == c
    final = int(np.flatnonzero(filled)[-1])
    last = data[first[final]:ends[final]].split(None, 1)[0]
    lines = np.flatnonzero(vertex)
    if not len(lines):
        return number + len(starts), last
    # the bytes after each `vertex`, to the end of its line
    edge = np.zeros(len(b) + 1, np.int8)
    edge[first[lines] + 6] = 1
    edge[ends[lines]] -= 1
    inside = np.cumsum(edge[:-1], dtype=np.int8).astype(bool)
    words = np.bincount(np.searchsorted(ends, np.flatnonzero(word_starts(b) & inside),
                                        side="right"), minlength=len(starts))[lines]
    values = numbers_of(b[inside].tobytes()) if (words == 3).all() else None
    if values is not None and values.size == 3 * len(lines):
        bad = ~(np.abs(values.reshape(-1, 3)) <= FLOAT32_MAX).all(axis=1)
        if not bad.any():
            return number + len(starts), last
        lines = lines[bad]
    for k in lines:                             # one at a time: to name the line
        line = data[starts[k]:ends[k]]
        try:
            xyz = [float(w) for w in line.split()[1:]]
        except ValueError:
            xyz = []
        if len(xyz) != 3:
            raise MeshFileError(f"line {number + k + 1}: expected 'vertex X Y Z', got "
                                f"{line.strip()[:80]!r}")
        if not all(abs(v) <= FLOAT32_MAX for v in xyz):
            raise MeshFileError(f"line {number + k + 1}: a corner that is not finite "
                                f"({line.strip().decode(errors='replace')})")
    return number + len(starts), last
