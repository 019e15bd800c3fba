"""The STL part of batch's mesh check (`meshcheck`): a binary STL must be 84 + 50 x its
triangle count bytes, read with np.frombuffer; an ascii one must end with `endsolid`."""

from __future__ import annotations

import struct

import numpy as np

from .meshbase import CHUNK, FLOAT32_MAX, MeshFileError

__all__ = ["check_stl"]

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
    last = b""
    for number, line in enumerate(f, start=1):
        words = line.split()
        if words:
            last = words[0]
        if words[:1] == [b"vertex"]:
            try:
                xyz = [float(w) for w in words[1:]]
            except ValueError:
                xyz = []
            if len(xyz) != 3:
                raise MeshFileError(f"line {number}: expected 'vertex X Y Z', got "
                                    f"{line.strip()[:80]!r}")
            if not all(abs(v) <= FLOAT32_MAX for v in xyz):
                raise MeshFileError(f"line {number}: a corner that is not finite "
                                    f"({line.strip().decode(errors='replace')})")
    if last != b"endsolid":
        raise MeshFileError("an ascii STL that does not end with 'endsolid': it is cut off")
