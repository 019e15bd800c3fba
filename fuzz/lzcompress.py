"""LZString's `compressToBase64`, for the fuzz targets and seeds only: it makes the `.json.lz`
seeds of the Leap corpus and gives the `lzstring` target an independent round trip (text ->
this compressor -> handsculpt's decoder -> the same text).

Written from the algorithm's description (pieroxy's lz-string), the encoder side of
`handsculpt.logs.importers.lzstring`: the text as UTF-16 code units; a dictionary of strings numbered from
3 (0 = an 8-bit literal follows, 1 = a 16-bit literal follows, 2 = end of stream); each longest
known prefix is written as its number, a character seen for the first time as code 0 or 1 and
the character itself; every number `width` bits, least significant first; the width starts at 2
and grows by one each time the numbers would outgrow it. The bits go out 6 to a base64
character, most significant first, and '=' pads the text to a multiple of 4.
"""

from __future__ import annotations

_ALPHABET = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"


class _Bits:
    """The output bit stream: numbers least significant bit first, 6 bits a character."""

    def __init__(self) -> None:
        self.bits: list[int] = []

    def write(self, value: int, width: int) -> None:
        self.bits.extend((value >> k) & 1 for k in range(width))

    def text(self) -> str:
        # lz-string's flush always writes at least one more bit: a whole zero character when
        # the stream ends on a character boundary.
        bits = self.bits + [0] * (6 - len(self.bits) % 6)
        chars = [_ALPHABET[int("".join(map(str, bits[i:i + 6])), 2)]
                 for i in range(0, len(bits), 6)]
        return "".join(chars) + "=" * (-len(chars) % 4)


def compress_to_base64(text: str) -> str:
    """`text` compressed as LZString's compressToBase64 does it."""
    if not text:
        return ""
    data = text.encode("utf-16-le", "surrogatepass")
    units = [chr(data[i] | data[i + 1] << 8) for i in range(0, len(data), 2)]
    out = _Bits()
    numbers: dict[str, int] = {}
    fresh: set[str] = set()              # characters numbered but not yet written as literals
    width, enlarge = 2, 2

    def grow() -> None:
        nonlocal width, enlarge
        enlarge -= 1
        if enlarge == 0:
            enlarge, width = 1 << width, width + 1

    def emit(w: str) -> None:
        if w in fresh:
            code = ord(w)
            out.write(0 if code < 256 else 1, width)
            out.write(code, 8 if code < 256 else 16)
            grow()
            fresh.discard(w)
        else:
            out.write(numbers[w], width)

    w = ""
    for c in units:
        if c not in numbers:
            numbers[c] = len(numbers) + 3
            fresh.add(c)
        if w + c in numbers:
            w += c
            continue
        emit(w)
        grow()
        numbers[w + c] = len(numbers) + 3
        w = c
    emit(w)
    grow()
    out.write(2, width)
    return out.text()
