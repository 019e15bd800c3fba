"""The OSC wire level under `devices.osc`: a datagram split into its messages, messages python-osc
would misread refused, and HandSculpt's addresses read into what they name (which hand, which
layout). The protocol itself is described in `devices.osc`'s module docstring.

Pure functions on bytes and strings; imports nothing of handsculpt but the hand ids.
"""

from __future__ import annotations

import dataclasses

from ..hands import HANDS

__all__ = [
    "ADDRESS_CAMERA_STATUS",
    "ADDRESS_JOINTS",
    "ADDRESS_WRIST",
    "Address",
    "Malformed",
    "Unparsable",
    "joints_address",
    "read_address",
    "check_message",
    "split_datagram",
    "wrist_address",
]

PREFIX = "/handsculpt"
ADDRESS_JOINTS = PREFIX + "/joints"
ADDRESS_WRIST = PREFIX + "/wrist"
ADDRESS_CAMERA_STATUS = PREFIX + "/camera/status"
# What follows the prefix (after the hand, where one is named) on a joints or a wrist address.
_JOINTS, _WRIST = "joints", "wrist"

# OSC bundles: the "#bundle" string and the time tag, then elements, each an int32 size and that
# many bytes. Senders nest a level or two; the cap keeps a hostile datagram's nesting (a 64 KB
# datagram could nest 3000 deep) from costing a deep recursion.
BUNDLE_PREFIX = b"#bundle\x00"
_BUNDLE_HEADER = 16
MAX_BUNDLE_DEPTH = 8
# The OSC type tags python-osc decodes. It skips any other tag without reading its bytes, so the
# arguments after one would be read from the wrong place: a message with one is refused.
_KNOWN_TAGS = frozenset(b"ihfdsbrmtTFN[]")
# The bytes each fixed-size type's argument takes (s and b say their own size; T F N [ ] none).
_FIXED_SIZES = {ord("i"): 4, ord("f"): 4, ord("r"): 4, ord("m"): 4, ord("h"): 8, ord("d"): 8,
                ord("t"): 8}


class Malformed(Exception):
    """One message that cannot be used; its text goes to stats.last_error."""


class Unparsable(Exception):
    """A datagram whose structure is broken: nothing in it can be used."""


def split_datagram(dgram: bytes, depth: int = 0) -> list[bytes | Malformed]:
    """The messages of a datagram (one message, or the elements of bundles, depth first) as their
    bytes, with a Malformed in place of an element that is neither a message nor a bundle.

    Raises Unparsable for a broken bundle: an element size that is negative, not a multiple of 4
    or past the end (python-osc would loop forever on some negative sizes, or drop the rest
    without a word), or nesting deeper than MAX_BUNDLE_DEPTH.
    """
    if dgram.startswith(b"/"):
        return [dgram]
    if not dgram.startswith(BUNDLE_PREFIX):
        raise Unparsable("neither an OSC message nor a bundle")
    if depth >= MAX_BUNDLE_DEPTH:
        raise Unparsable(f"bundles nested more than {MAX_BUNDLE_DEPTH} deep")
    if len(dgram) < _BUNDLE_HEADER:
        raise Unparsable(f"bundle of {len(dgram)} bytes has no time tag")
    parts: list[bytes | Malformed] = []
    index = _BUNDLE_HEADER
    while index < len(dgram):
        if index + 4 > len(dgram):
            raise Unparsable(f"bundle element at byte {index}: its size is cut off")
        size = int.from_bytes(dgram[index:index + 4], "big", signed=True)
        start = index + 4
        if size < 0 or size % 4 or start + size > len(dgram):
            raise Unparsable(f"bundle element at byte {index}: size {size} is not a multiple "
                             f"of 4 from 0 to the {len(dgram) - start} bytes left")
        element = dgram[start:start + size]
        if element.startswith(BUNDLE_PREFIX):
            parts.extend(split_datagram(element, depth + 1))
        elif element.startswith(b"/"):
            parts.append(element)
        else:
            parts.append(Malformed(f"bundle element at byte {index} ({size} bytes) is neither "
                                   "a message nor a bundle"))
        index = start + size
    if not parts:                       # a bundle cut off after its time tag, or sent empty
        parts.append(Malformed(f"bundle of {len(dgram)} bytes has no elements"))
    return parts


def _padded(end: int) -> int:
    """Where the next OSC field starts after a string or blob ending at `end` (a multiple of 4)."""
    return (end + 3) // 4 * 4


def _string_end(message: bytes, start: int, what: str) -> int:
    """The end, padding included, of the NUL-terminated string at `start`; Malformed when the
    message ends before its NUL or its padding."""
    nul = message.find(b"\0", start)
    end = _padded(nul + 1)
    if nul < 0 or end > len(message):
        raise Malformed(f"message of {len(message)} bytes: {what} at byte {start} is cut off")
    return end


def check_message(message: bytes) -> None:
    """Malformed for an OSC message python-osc would misread: a type tag it does not decode (it
    skips the tag without its bytes, so every argument after it would be read from the wrong
    place); an address, type tag string or argument cut off by the end of the message (python-osc
    pads a cut float or integer with zero bytes and reads 0.0 or a wrong value); or bytes left
    after the last argument. A message without type tags (an address alone) has no arguments."""
    index = _string_end(message, 0, "the address")
    if index == len(message):
        return
    if message[index:index + 1] != b",":
        raise Malformed(f"message of {len(message)} bytes: its type tags at byte {index} do not "
                        "start with ','")
    tags_start, index = index + 1, _string_end(message, index, "the type tag string")
    tags = message[tags_start:message.index(b"\0", tags_start)]
    for tag in tags:
        if tag not in _KNOWN_TAGS:
            raise Malformed(f"message of {len(message)} bytes: unsupported OSC type tag "
                            f"{chr(tag)!r}")
    argument = 0
    for tag in tags:
        if tag in _FIXED_SIZES:
            end = index + _FIXED_SIZES[tag]
        elif tag == ord("s"):
            end = _string_end(message, index, f"argument {argument} (s)")
        elif tag == ord("b"):
            size = int.from_bytes(message[index:index + 4], "big", signed=True) \
                if index + 4 <= len(message) else 0
            end = index + 4 + _padded(max(size, 0))
            if size < 0:
                raise Malformed(f"message of {len(message)} bytes: argument {argument} (b) "
                                f"has size {size}")
        else:                               # T F N [ ]: no bytes
            argument += tag not in b"[]"
            continue
        if end > len(message):
            raise Malformed(f"message of {len(message)} bytes: argument {argument} "
                            f"({chr(tag)}) at byte {index} needs {end - index} bytes, "
                            f"{len(message) - index} left: the message is cut off")
        index, argument = end, argument + 1
    if index != len(message):
        raise Malformed(f"message of {len(message)} bytes: {len(message) - index} bytes after "
                        f"its {argument} arguments")


@dataclasses.dataclass(frozen=True)
class Address:
    """What an address names: kind "joints", "wrist" or "camera status"; the hand it names
    (None: none, the receiver's own hand applies); the layout a per-layout joints address
    names (None: the first argument names it)."""

    kind: str
    hand: str | None = None
    layout: str | None = None


def read_address(address: str) -> Address:
    """The Address of an OSC address; Malformed for an address outside the scheme or a hand
    that is neither "left" nor "right" (the layout is not checked here)."""
    if address == ADDRESS_CAMERA_STATUS:
        return Address("camera status")
    parts = address.split("/")
    if parts[:2] != ["", PREFIX[1:]] or len(parts) < 3:
        raise Malformed(f"unknown address {address!r}")
    rest, hand = parts[2:], None
    if rest[0] not in (_JOINTS, _WRIST) and len(rest) > 1 and rest[1] in (_JOINTS, _WRIST):
        hand, rest = rest[0], rest[1:]
        if hand not in HANDS:
            raise Malformed(f"{address}: unknown hand {hand!r}, expected "
                            f"{' or '.join(repr(h) for h in HANDS)}")
    if rest == [_WRIST]:
        return Address("wrist", hand)
    if rest[0] == _JOINTS:
        return Address("joints", hand, "/".join(rest[1:]) if len(rest) > 1 else None)
    raise Malformed(f"unknown address {address!r}")


def joints_address(hand: str | None = None, layout: str | None = None) -> str:
    """/handsculpt[/<hand>]/joints[/<layout>]: a hand's joints (no hand: the old address)."""
    head = PREFIX if hand is None else f"{PREFIX}/{hand}"
    return f"{head}/{_JOINTS}" + ("" if layout is None else f"/{layout}")


def wrist_address(hand: str | None = None) -> str:
    """/handsculpt[/<hand>]/wrist."""
    return (PREFIX if hand is None else f"{PREFIX}/{hand}") + f"/{_WRIST}"
