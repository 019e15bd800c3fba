"""The OBJ part of batch's mesh check (`meshcheck`).

An OBJ is read in blocks of 16 MiB of whole lines, each cut into runs of one keyword; a run of
`v` lines or of faces is checked in a few whole-run operations (`meshtext`, and numpy's number
parser), and only a run that fails is read again line by line, to name the line. What is
refused, and what a cut-off OBJ is taken to be: `meshcheck`'s docstring.
"""

from __future__ import annotations

import numpy as np

from .base import FLOAT32_MAX, MeshFileError, numbers_of, shown
from .text import KEYWORDS, face_corners, line_keywords, words_per_line

__all__ = ["check_obj"]

# Bytes read at a time (a block ends at its last newline).
_BYTES = 1 << 24
# How many numbers each vertex record may have: v x y z [w] or v x y z r g b [a]; vt u [v [w]];
# vn x y z.
_COUNTS = {b"v": (3, 4, 6, 7), b"vt": (1, 2, 3), b"vn": (3,)}


def check_obj(f, size: int) -> None:
    counts = {b"v": 0, b"vt": 0, b"vn": 0}
    number, rest = 0, b""                       # lines read so far, a line not yet ended
    while True:
        block = f.read(_BYTES)
        data = rest + block
        if not block:
            if data:                            # the last line, which has no newline
                _block(data, number, counts)
            return
        cut = data.rfind(b"\n") + 1
        rest = data[cut:]
        if cut:
            number = _block(data[:cut], number, counts)


def _block(data: bytes, number: int, counts: dict) -> int:
    """Checks the whole lines of data, a run of one keyword at a time; the lines read after."""
    starts, ends, codes = line_keywords(data)
    edges = np.flatnonzero(np.diff(codes)) + 1
    for first, stop in zip(np.concatenate(([0], edges)), np.concatenate((edges, [len(codes)]))):
        keyword = KEYWORDS.get(int(codes[first]))
        if keyword is not None:
            text = data[starts[first]:ends[stop - 1]]
            if keyword == b"f":
                _faces(text, int(stop - first), number + int(first), counts)
            else:
                _vertices(keyword, text, int(stop - first), number + int(first), counts)
    return number + len(codes)


def _vertices(keyword: bytes, text: bytes, lines: int, number: int, counts: dict) -> None:
    wanted = _COUNTS[keyword]
    width = words_per_line(text, lines) - 1
    if width.min() == width.max() and int(width[0]) in wanted and text.endswith(b"\n"):
        values = numbers_of(text.replace(keyword, b" "))
        if values is not None and values.size == int(width[0]) * lines and \
                (keyword != b"v" or (np.abs(values) <= FLOAT32_MAX).all()):
            counts[keyword] += lines
            return
    for k, line in enumerate(text.splitlines(keepends=True)):     # one at a time: to name it
        counts[keyword] += 1
        where = f"line {number + k + 1}"
        try:
            xyz = [float(w) for w in _words(line)[1:]]
        except ValueError:
            xyz = []
        if len(xyz) not in wanted:
            raise MeshFileError(f"{where}: expected {_expected(keyword)}, got "
                                f"{_text(line)}{_cut(line)}")
        if keyword == b"v":
            for axis, value in zip("xyz", xyz):
                if not abs(value) <= FLOAT32_MAX:
                    raise MeshFileError(f"{where}: vertex {counts[b'v']} is not finite: "
                                        f"{axis} = {shown(value)}")


def _words(line: bytes) -> list[bytes]:
    """The words of a line before a `#` comment (Blender's importer reads `f 1 2 3 # tri`)."""
    return line.split(b"#", 1)[0].split()


def _expected(keyword: bytes) -> str:
    return {b"v": "'v X Y Z' (or with W, or R G B)", b"vt": "'vt U [V [W]]'",
            b"vn": "'vn X Y Z'"}[keyword]


def _text(line: bytes) -> str:
    return repr(line.strip()[:80].decode("utf-8", errors="replace"))


def _cut(line: bytes) -> str:
    return "" if line.endswith(b"\n") else " on the last line, which has no newline: the " \
        "file is cut off"


def _faces(text: bytes, lines: int, number: int, counts: dict) -> None:
    refs = face_corners(text, lines) if text.endswith(b"\n") else None
    if refs is not None and all(_in_range(refs[kind], counts[kind]).all() for kind in refs):
        return
    for k, line in enumerate(text.splitlines(keepends=True)):
        where = f"line {number + k + 1}"
        corners = _words(line)[1:]
        if len(corners) < 3:
            raise MeshFileError(f"{where}: a face needs 3 corners or more, got {_text(line)}"
                                f"{_cut(line)}")
        for corner in corners:
            parts = corner.split(b"/")
            try:
                if len(parts) > 3 or (len(parts) == 3 and not parts[2]) or \
                        (len(parts) == 2 and not parts[1]):
                    raise ValueError
                refs = [int(p) if p else None for p in parts]
                if refs[0] is None:
                    raise ValueError
            except ValueError:
                raise MeshFileError(f"{where}: face corner {_text(corner)} is not v, v/vt, "
                                    f"v//vn or v/vt/vn{_cut(line)}") from None
            for ref, kind, name in zip(refs, (b"v", b"vt", b"vn"),
                                       ("vertex", "texture coordinate", "normal")):
                if ref is not None and not _in_range(np.array([ref]), counts[kind])[0]:
                    raise MeshFileError(
                        f"{where}: face corner {_text(corner)} names {name} {ref}, and "
                        f"{_counted(counts[kind], name)} defined before this line (out of "
                        f"range, or the file is cut off){_cut(line)}")


def _counted(count: int, name: str) -> str:
    plural = {"vertex": "vertices"}.get(name, name + "s")
    return f"only 1 {name} is" if count == 1 else f"{'only ' if count else ''}{count} " \
        f"{plural} are"


def _in_range(refs: np.ndarray, count: int) -> np.ndarray:
    """OBJ references: 1..count, or -count..-1 counted back from the last."""
    return ((refs >= 1) & (refs <= count)) | ((refs < 0) & (refs >= -count))
