"""The records of a PLY file, for batch's mesh check (`meshcheck`, `meshply`): binary records
read a chunk at a time with np.frombuffer, ascii ones a chunk of lines at a time with numpy's
number parser (the words of each line counted in numpy); each chunk's vertices checked finite and
its faces' indices in range in whole-array operations, and only an ascii chunk that fails the fast
path read again line by line, to name the line."""

from __future__ import annotations

import dataclasses

import numpy as np

from .base import CHUNK, FLOAT32_MAX, MeshFileError, numbers_of, shown
from .text import words_per_line

__all__ = ["AsciiPly", "BinaryPly", "Element"]

# Bytes of an ascii PLY read at a time.
_BYTES = 1 << 20
_INDICES = ("vertex_indices", "vertex_index")
_NAMES = {"vertex": "vertices", "face": "faces"}


@dataclasses.dataclass
class Element:
    name: str
    count: int
    scalars: list = dataclasses.field(default_factory=list)     # (name, numpy type)
    lists: list = dataclasses.field(default_factory=list)       # (name, count type, item type)
    order: list = dataclasses.field(default_factory=list)       # property names in file order

    @property
    def plural(self) -> str:
        return _NAMES.get(self.name, f"{self.name} records")


def _finite(element: Element, values: dict, first: int, where) -> None:
    """MeshFileError naming the first vertex of a chunk whose x, y or z is not finite in
    float32; values: property name -> array of the chunk, first: the chunk's first record."""
    if element.name != "vertex":
        return
    for axis in ("x", "y", "z"):
        column = values.get(axis)
        if column is None:
            continue
        column = np.asarray(column, dtype=np.float64)
        bad = ~(np.abs(column) <= FLOAT32_MAX)
        if bad.any():
            k = int(np.argmax(bad))
            raise MeshFileError(f"vertex {first + k} ({where(first + k)}) is not finite: "
                                f"{axis} = {shown(column[k])}")


def _indices(element: Element, name: str, rows, counts, first: int, vertices: int,
             where) -> None:
    """MeshFileError for a face index outside [0, vertices); rows: (records, k) array of one
    chunk (or a flat array with counts: the corners of each record)."""
    if element.name != "face" or name not in _INDICES:
        return
    flat = np.asarray(rows, dtype=np.float64).reshape(-1)
    bad = ~((flat >= 0) & (flat < vertices) & (flat == np.floor(flat)))
    if not bad.any():
        return
    k = int(np.argmax(bad))
    record = k // counts if isinstance(counts, int) else int(np.searchsorted(
        np.cumsum(counts), k, side="right"))
    raise MeshFileError(f"face {first + record} ({where(first + record)}): vertex index "
                        f"{flat[k]:g} is out of range (the file has {vertices} vertices)")


class BinaryPly:
    def __init__(self, f, start: int, order: str, size: int):
        self.f, self.position, self.order, self.size = f, start, order, size

    def fits(self, element: Element, record: int, at: int, k: int, item: np.dtype) -> None:
        """A cut-off MeshFileError where a list of k items at byte `at` runs past the file's
        end: checked before its bytes are read (a count of 2e9 would allocate them)."""
        if at + k * item.itemsize > self.size:
            raise MeshFileError(f"the file ends at byte {self.size}, inside {element.name} "
                                f"{record} of {element.count}: it is cut off, or its list "
                                f"count is wrong ({k} items from byte {at} need "
                                f"{k * item.itemsize} bytes, {self.size - at} are left)")

    def cut(self, element: Element, record: int, at: int):
        return MeshFileError(f"the file ends at byte {at}, inside {element.name} {record} of "
                             f"{element.count}: it is cut off")

    def element(self, element: Element, vertices: int) -> None:
        dtype = np.dtype([(n, self.order + t) for n, t in element.scalars])
        if not element.lists:
            self._fixed(element, dtype)
        elif len(element.order) == 1:
            self._lists(element, vertices)
        else:
            self._walk(element, vertices)

    def _fixed(self, element: Element, dtype: np.dtype) -> None:
        done = 0
        while done < element.count:
            n = min(CHUNK, element.count - done)
            buf = self.f.read(n * dtype.itemsize)
            if len(buf) < n * dtype.itemsize:
                raise self.cut(element, done + len(buf) // max(dtype.itemsize, 1),
                               self.position + len(buf))
            rows = np.frombuffer(buf, dtype)
            start = self.position
            _finite(element, {name: rows[name] for name in dtype.names or ()}, done,
                    lambda k: f"byte {start + (k - done) * dtype.itemsize}")
            self.position += len(buf)
            done += n

    def _lists(self, element: Element, vertices: int) -> None:
        """Records of one list (faces): a run of records of one length (all triangles, say)
        read as one array, until a record of another length starts the next run."""
        name, count_type, item_type = element.lists[0]
        count_type = np.dtype(self.order + count_type)
        item_type = np.dtype(self.order + item_type)
        done, position = 0, self.position
        while done < element.count:
            self.f.seek(position)
            head = self.f.read(count_type.itemsize)
            if len(head) < count_type.itemsize:
                raise self.cut(element, done, position + len(head))
            k = int(np.frombuffer(head, count_type)[0])
            if k < 0:
                raise MeshFileError(f"{element.name} {done} (byte {position}): a list of {k} "
                                    "items")
            self.fits(element, done, position + count_type.itemsize, k, item_type)
            record = np.dtype([("n", count_type), ("items", item_type, (k,))])
            self.f.seek(position)
            buf = self.f.read(min(CHUNK, element.count - done) * record.itemsize)
            rows = np.frombuffer(buf, record, len(buf) // record.itemsize)
            if not len(rows):
                raise self.cut(element, done, position + len(buf))
            same = rows["n"] == k
            run = len(rows) if same.all() else int(np.argmin(same))
            _indices(element, name, rows["items"][:run], k, done, vertices,
                     lambda r: f"byte {position + (r - done) * record.itemsize}")
            position += run * record.itemsize
            done += run
        self.position = position
        self.f.seek(position)

    def _walk(self, element: Element, vertices: int) -> None:
        """Records of scalars and lists, one at a time (other elements than faces)."""
        types = dict(element.scalars)
        lists = {name: (np.dtype(self.order + c), np.dtype(self.order + t))
                 for name, c, t in element.lists}
        for record in range(element.count):
            for name in element.order:
                if name in types:
                    size = np.dtype(types[name]).itemsize
                    if len(self.f.read(size)) < size:
                        raise self.cut(element, record, self.f.tell())
                    continue
                count_type, item_type = lists[name]
                head = self.f.read(count_type.itemsize)
                if len(head) < count_type.itemsize:
                    raise self.cut(element, record, self.f.tell())
                k = int(np.frombuffer(head, count_type)[0])
                self.fits(element, record, self.f.tell(), max(k, 0), item_type)
                body = self.f.read(max(k, 0) * item_type.itemsize)
                if k < 0 or len(body) < k * item_type.itemsize:
                    raise self.cut(element, record, self.f.tell())
                at = self.f.tell()
                _indices(element, name, np.frombuffer(body, item_type), k, record, vertices,
                         lambda r: f"byte {at}")
        self.position = self.f.tell()


class AsciiPly:
    def __init__(self, f, start: int, head_lines: int):
        self.f, self.line = f, head_lines          # lines read so far
        self.rest = b""                             # read, not yet checked

    def _take(self, n: int) -> tuple[bytes, int]:
        """The next n lines as one bytes object (fewer at the file's end) and how many."""
        while self.rest.count(b"\n") < n:
            more = self.f.read(_BYTES)
            if not more:
                text, self.rest = self.rest, b""
                return text, text.count(b"\n") + (not text.endswith(b"\n") and bool(text))
            self.rest += more
        cut = int(np.flatnonzero(np.frombuffer(self.rest, np.uint8) == 10)[n - 1]) + 1
        text, self.rest = self.rest[:cut], self.rest[cut:]
        return text, n

    def element(self, element: Element, vertices: int) -> None:
        done = 0
        while done < element.count:
            n = min(CHUNK, element.count - done)
            text, got = self._take(n)
            if got < n:
                raise MeshFileError(f"the file ends at line {self.line + got + 1}, before "
                                    f"{element.name} {done + got} of {element.count}: it is "
                                    "cut off")
            first_line = self.line + 1 - done
            self._chunk(element, text, n, done, vertices,
                        lambda k, first_line=first_line: f"line {first_line + k}")
            self.line += n
            done += n

    def _chunk(self, element: Element, text: bytes, lines: int, first: int, vertices: int,
               where) -> None:
        width = len(element.order)
        words = words_per_line(text, lines)
        if not element.lists:
            values = numbers_of(text) if (words == width).all() else None
            if values is not None:
                rows = values.reshape(lines, width)
                _finite(element, {name: rows[:, k] for k, name in enumerate(element.order)},
                        first, where)
                return
        elif element.order == [element.lists[0][0]] and (words == words[0]).all():
            values = numbers_of(text)                       # faces: one list a record
            if values is not None and values.size:
                k = int(values[0])
                if k >= 0 and words[0] == k + 1 and np.all(values[::k + 1] == k):
                    rows = values.reshape(lines, k + 1)[:, 1:]
                    _indices(element, element.order[0], rows, k, first, vertices, where)
                    return
        for k, line in enumerate(text.splitlines(keepends=True)):    # one at a time: to name it
            self._record(element, line, first + k, vertices, where)

    def _record(self, element: Element, line: bytes, record: int, vertices: int,
                where) -> None:
        words = line.split()
        lists = {name for name, _, _ in element.lists}
        values, index = {}, 0
        try:
            for name in element.order:
                if name in lists:
                    count = int(words[index])
                    if count < 0:
                        raise ValueError
                    items = [float(w) for w in words[index + 1:index + 1 + count]]
                    if len(items) != count:
                        raise IndexError
                    _indices(element, name, np.array(items), count, record, vertices, where)
                    index += 1 + count
                else:
                    values[name] = np.array([float(words[index])])
                    index += 1
        except (IndexError, ValueError):
            cut = "" if line.endswith(b"\n") else ", on the last line, which has no newline: " \
                "the file is cut off"
            raise MeshFileError(f"{element.name} {record} ({where(record)}): expected "
                                f"{' '.join(element.order)}, got "
                                f"{line.strip()[:80].decode(errors='replace')!r}{cut}") from None
        if index != len(words):
            raise MeshFileError(f"{element.name} {record} ({where(record)}): {len(words)} "
                                f"values, expected {index}")
        _finite(element, values, record, where)
