"""LZString's `decompressFromBase64`, written from the algorithm's description (pieroxy's
lz-string, the compressor the leapjs-playback recorder stores its `.json.lz` files with).

The compressed text is base64 (alphabet A-Z a-z 0-9 + /, '=' padding), 6 bits a character, most
significant bit first. The decoder reads that bit stream in tokens: each token is a number of
`width` bits, least significant bit first. It keeps a dictionary of strings, entries 0, 1 and 2
being codes: 0 = an 8-bit character follows, 1 = a 16-bit character (a UTF-16 code unit) follows,
2 = end of stream. A literal character becomes a new dictionary entry; any other code names an
entry (or the one about to be made: the previous string plus its own first character). After each
string the previous string plus the first character of this one is added. The token width starts
at 2 for the first token and 3 after, and grows by one bit each time the dictionary fills the
current width (the `enlarge` counter).

Strings are built of UTF-16 code units, as in JavaScript, and joined into a Python string at the
end (surrogate pairs combined), so non-BMP characters survive.

Errors (a character outside the alphabet, a stream that ends before its end code, a code naming
no entry, an output past `MAX_LENGTH`) raise `LZStringError` with the character position.

The output is bounded: each code names a string at most one longer than the one before, so a
hostile text of n characters can decompress to some n^2 / 10 characters (a 60 KB file to hundreds
of megabytes, 1 MB to tens of gigabytes, with work to match). MAX_LENGTH caps it at 2^28 code
units (a 256 MB JSON text: over ten minutes of 110 fps Leap playback frames), and the work is
linear in the output.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MAX_LENGTH", "LZStringError", "decompress_from_base64"]

# The most UTF-16 code units decompress_from_base64 makes (see the module docstring).
MAX_LENGTH = 1 << 28

_ALPHABET = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"
# Byte -> 6-bit value, 255 for a byte outside the alphabet ('=' padding is cut off first).
_VALUE = np.full(256, 255, dtype=np.uint8)
_VALUE[np.frombuffer(_ALPHABET.encode("ascii"), dtype=np.uint8)] = np.arange(64, dtype=np.uint8)


class LZStringError(ValueError):
    """The text is not LZString compressToBase64 output; says at which character it went wrong."""


def _bit_string(text: str) -> str:
    """The text's bits, '0'/'1', 6 per character, most significant first."""
    raw = np.frombuffer(text.encode("ascii", "replace"), dtype=np.uint8)
    values = _VALUE[raw]
    bad = np.flatnonzero(values == 255)
    if len(bad):
        where = int(bad[0])
        raise LZStringError(f"character {where}: {text[where]!r} is not a base64 character")
    bits = np.unpackbits(values[:, None], axis=1)[:, 2:]     # the low 6 bits of each byte
    return (bits.reshape(-1) + ord("0")).astype(np.uint8).tobytes().decode("ascii")


def decompress_from_base64(text: str, max_length: int | None = None) -> str:
    """Decompresses LZString `compressToBase64` output back to the original string.

    Whitespace around the text and '=' padding are ignored. An empty text gives "". An output of
    more than max_length code units (default MAX_LENGTH) is an LZStringError.
    """
    limit = MAX_LENGTH if max_length is None else max_length
    text = text.strip().rstrip("=")
    if not text:
        return ""
    bits = _bit_string(text)
    total = len(bits)
    pos = 0

    def read(width: int) -> int:
        nonlocal pos
        if pos + width > total:
            raise LZStringError(f"character {pos // 6}: the stream ends before its end code")
        # Bits arrive least significant first: reverse the slice to read it as a binary number.
        value = int(bits[pos:pos + width][::-1], 2)
        pos += width
        return value

    def literal(code: int) -> str | None:
        if code == 0:
            return chr(read(8))
        if code == 1:
            return chr(read(16))
        return None

    first = read(2)
    if first == 2:
        return ""
    w = literal(first)
    if w is None:
        raise LZStringError("character 0: the stream does not start with a literal")
    entries: list[str] = ["", "", "", w]         # 0..2 are the codes, not strings
    out = [w]
    length = len(w)
    width, enlarge = 3, 4
    while True:
        start = pos
        code = read(width)
        if code == 2:
            break
        if code < 2:
            entries.append(literal(code))
            code = len(entries) - 1
            enlarge -= 1
            if enlarge == 0:
                enlarge, width = 1 << width, width + 1
        if code < len(entries):
            entry = entries[code]
        elif code == len(entries):
            entry = w + w[0]
        else:
            raise LZStringError(f"character {start // 6}: code {code} names no dictionary "
                                f"entry (there are {len(entries)})")
        length += len(entry)
        if length > limit:
            raise LZStringError(f"character {start // 6}: the text decompresses to more than "
                                f"{limit} characters (damaged, or made to blow up)")
        out.append(entry)
        entries.append(w + entry[0])
        enlarge -= 1
        w = entry
        if enlarge == 0:
            enlarge, width = 1 << width, width + 1
    joined = "".join(out)
    # Code units -> characters: surrogate pairs become one character; a lone surrogate is damage.
    try:
        return joined.encode("utf-16-le", "surrogatepass").decode("utf-16-le")
    except UnicodeDecodeError as exc:
        raise LZStringError(f"the decompressed text holds a lone UTF-16 surrogate ({exc.reason})"
                            ) from None
