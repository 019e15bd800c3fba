"""The OBJ part of batch's mesh check (`meshcheck`).

An OBJ is read in chunks of lines, each cut into runs of one keyword; a run of `v` lines or of
faces is checked in a few whole-run operations (numpy's number parser, one regular expression),
and only a run that fails is read again line by line, to name the line. What is refused, and what
a cut-off OBJ is taken to be: `meshcheck`'s docstring.
"""

from __future__ import annotations

import itertools
import re

import numpy as np

from .meshbase import CHUNK, FLOAT32_MAX, MeshFileError, numbers_of, shown

__all__ = ["check_obj"]

# Lines read at a time.
_LINES = CHUNK
# How many numbers each vertex record may have: v x y z [w] or v x y z r g b [a]; vt u [v [w]];
# vn x y z.
_COUNTS = {b"v": (3, 4, 6, 7), b"vt": (1, 2, 3), b"vn": (3,)}
# Faces and lines of OBJ: corners v, v/vt, v//vn or v/vt/vn, integers (negative: counted back
# from the last defined).
_INT = rb"[+-]?\d+"
_CORNER = rb"%s(?:/%s(?:/%s)?|//%s)?" % (_INT, _INT, _INT, _INT)
_FACES = re.compile(rb"(?:[ \t]*f(?:[ \t]+%s){3,}[ \t]*\r?\n)*" % _CORNER)
_VERTEX_REFS = re.compile(rb"[ \t](%s)" % _INT)
_UV_REFS = re.compile(rb"[ \t]%s/(%s)" % (_INT, _INT))
_NORMAL_REFS = re.compile(rb"[ \t]%s/(?:%s)?/(%s)" % (_INT, _INT, _INT))


def _keyword(line: bytes) -> bytes:
    words = line.split(None, 1)
    return words[0] if words else b""


def check_obj(f, size: int) -> None:
    counts = {b"v": 0, b"vt": 0, b"vn": 0}
    number = 0                                  # lines read so far
    while True:
        lines = list(itertools.islice(f, _LINES))
        if not lines:
            return
        runs = [(keyword, list(run)) for keyword, run in itertools.groupby(lines, key=_keyword)]
        if not lines[-1].endswith(b"\n"):     # the file's last line: checked on its own
            keyword, run = runs.pop()
            if len(run) > 1:
                runs.append((keyword, run[:-1]))
            runs.append((keyword, run[-1:]))
        for keyword, run in runs:
            if keyword in _COUNTS:
                _vertices(keyword, run, number, counts)
            elif keyword == b"f":
                _faces(run, number, counts)
            number += len(run)


def _vertices(keyword: bytes, run: list, number: int, counts: dict) -> None:
    wanted = _COUNTS[keyword]
    width = len(run[0].split()) - 1             # each line as many numbers as the first
    values = numbers_of(b"".join(run).replace(keyword, b" ")) if len(run) > 1 else None
    if values is not None and width in wanted and values.size == width * len(run) and \
            (keyword != b"v" or (np.abs(values) <= FLOAT32_MAX).all()):
        counts[keyword] += len(run)
        return
    for k, line in enumerate(run):              # one at a time: to name the line
        counts[keyword] += 1
        where = f"line {number + k + 1}"
        try:
            xyz = [float(w) for w in line.split()[1:]]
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


def _expected(keyword: bytes) -> str:
    return {b"v": "'v X Y Z' (or with W, or R G B)", b"vt": "'vt U [V [W]]'",
            b"vn": "'vn X Y Z'"}[keyword]


def _text(line: bytes) -> str:
    return repr(line.strip()[:80].decode("utf-8", errors="replace"))


def _cut(line: bytes) -> str:
    return "" if line.endswith(b"\n") else " on the last line, which has no newline: the " \
        "file is cut off"


def _faces(run: list, number: int, counts: dict) -> None:
    text = b"".join(run)
    if _FACES.fullmatch(text):
        for pattern, kind in ((_VERTEX_REFS, b"v"), (_UV_REFS, b"vt"), (_NORMAL_REFS, b"vn")):
            found = pattern.findall(text)
            if not found:
                continue
            try:
                refs = np.array(found).astype(np.int64)
            except OverflowError:
                break
            if not _in_range(refs, counts[kind]).all():
                break                           # the line by line pass names it
        else:
            return
    for k, line in enumerate(run):
        where = f"line {number + k + 1}"
        corners = line.split()[1:]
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
