"""Whole-array reading of OBJ text for batch's mesh check (`meshobj`): the lines of a block and
their keywords, the words of each line, and the corners of a run of faces with their indices
parsed, each in a few numpy operations over the bytes (no Python per line). Every function here is
a fast path: where a run is not plainly valid it answers None, and `meshobj` reads that run again
line by line, to name the line."""

from __future__ import annotations

import numpy as np

__all__ = ["END", "KEYWORDS", "SPACE", "face_corners", "line_keywords", "word_starts",
           "words_per_line"]

# Keyword codes of line_keywords: 0 is any other line (comments, groups, materials, blanks).
KEYWORDS = {1: b"v", 2: b"vt", 3: b"vn", 4: b"f"}
SPACE = np.zeros(256, bool)
SPACE[[32, 9, 13, 10, 11, 12]] = True          # bytes.split()'s whitespace
END = SPACE.copy()
END[0] = True                                  # a keyword ends at whitespace or the block's end
_FACE_BYTES = SPACE.copy()
_FACE_BYTES[48:58] = True
_FACE_BYTES[[45, 47, 102]] = True               # '-', '/', 'f'
# Longest index parsed here: 18 digits fit an int64 (longer: the slow path).
_POW10 = 10 ** np.arange(18, dtype=np.int64)


def line_keywords(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(starts, ends, codes) of the lines of data: the byte each starts at, the byte after its
    newline (or the end of data), and its keyword's code (KEYWORDS; 0 for any other)."""
    b = np.frombuffer(data, np.uint8)
    ends = np.flatnonzero(b == 10) + 1
    if not len(ends) or ends[-1] != len(b):
        ends = np.append(ends, len(b))
    starts = np.concatenate(([0], ends[:-1]))
    padded = np.concatenate((b, np.zeros(3, np.uint8)))
    c0, c1, c2 = (padded[starts + k] for k in range(3))
    codes = np.zeros(len(starts), np.int8)
    codes[(c0 == ord("v")) & END[c1]] = 1
    codes[(c0 == ord("v")) & (c1 == ord("t")) & END[c2]] = 2
    codes[(c0 == ord("v")) & (c1 == ord("n")) & END[c2]] = 3
    codes[(c0 == ord("f")) & END[c1]] = 4
    indented = np.flatnonzero(SPACE[c0] & (c0 != 10))
    for k in indented:                          # a line indented: rare, its first word
        words = data[starts[k]:ends[k]].split(None, 1)
        codes[k] = next((c for c, w in KEYWORDS.items() if words and words[0] == w), 0)
    return starts, ends, codes


def word_starts(b: np.ndarray) -> np.ndarray:
    space = SPACE[b]
    return ~space & np.concatenate(([True], space[:-1]))


def words_per_line(text: bytes, lines: int) -> np.ndarray:
    """How many whitespace-separated words each of the lines of text has."""
    b = np.frombuffer(text, np.uint8)
    line = np.searchsorted(np.flatnonzero(b == 10), np.flatnonzero(word_starts(b)))
    return np.bincount(line, minlength=lines)[:lines]


def face_corners(text: bytes, lines: int) -> dict | None:
    """The vertex, texture coordinate and normal indices of a run of face lines, text ending
    with a newline (each line `f` and 3 corners or more, each corner v, v/vt, v//vn or v/vt/vn
    of integers): {b"v": array, b"vt": array, b"vn": array}; None where any line is not plainly
    that."""
    b = np.frombuffer(text, np.uint8)
    n = len(b)
    if not n or b[-1] != 10 or np.bincount(b, minlength=256)[~_FACE_BYTES].any():
        return None
    # 'f' only as each line's first byte, followed by a space or a tab
    eff = np.flatnonzero(b == 102)
    if len(eff) != lines or eff[0] != 0 or (b[eff[1:] - 1] != 10).any() or \
            ((b[eff + 1] != 32) & (b[eff + 1] != 9)).any():
        return None
    # '-' only at a number's start (after a space or a '/'), before a digit
    minus = np.flatnonzero(b == 45)
    if ((b[minus - 1] > 32) & (b[minus - 1] != 47)).any() or \
            ((b[minus + 1] < 48) | (b[minus + 1] > 57)).any():
        return None
    # '/' between numbers, or '//' between two: never at a corner's start or end, never '///'
    slash = np.flatnonzero(b == 47)
    before, after = b[slash - 1], b[slash + 1]
    if ((before < 47) | (before > 57)).any() or ((after < 45) | (after == 46) | (after > 57) |
                                                  ((before == 47) & (after == 47))).any():
        return None
    # the numbers: runs of digits (whitespace, '-' and '/' between them), parsed digit by digit
    digit = (b >= 48) & (b <= 57)
    begin = np.flatnonzero(digit[1:] & ~digit[:-1]) + 1
    end = np.flatnonzero(digit[:-1] & ~digit[1:]) + 1
    length = end - begin
    if length.max(initial=0) > len(_POW10):
        return None
    numbers = np.zeros(len(begin), np.int64)
    for j in range(int(length.max(initial=0))):
        has = length > j
        numbers[has] += (b[end[has] - 1 - j].astype(np.int64) - 48) * _POW10[j]
    signed = b[begin - 1] == 45
    numbers[signed] *= -1
    separator = b[begin - 1 - signed]           # the byte before the number and its sign
    doubled = (separator == 47) & (b[np.maximum(begin - 2 - signed, 0)] == 47)
    # a number after whitespace starts a corner; its rank in it: 0, 1, 2
    opens = separator <= 32
    index = np.arange(len(begin))
    rank = index - np.maximum.accumulate(np.where(opens, index, 0))
    if (rank > 2).any() or (doubled & (rank != 1)).any() or \
            doubled[np.flatnonzero(rank == 2) - 1].any():
        return None
    # 3 corners or more on each line
    corners = np.diff(np.searchsorted(begin[opens], np.append(eff, n)))
    if (corners < 3).any():
        return None
    vn = (rank == 2) | doubled
    return {b"v": numbers[opens], b"vt": numbers[(rank == 1) & ~doubled], b"vn": numbers[vn]}
