"""Parsing the header line of an HSLOG file (see `handsculpt.logs` for the format): the JSON
object, its version and kind, the fields the reader relies on, and a two-hand log's hands and
per-hand fields; every refusal a LogFormatError naming the file, line 1 and the field."""

from __future__ import annotations

import json
from typing import Any

from .format import (
    ANGLES,
    MAGIC,
    MAX_HEADER_BYTES,
    MAX_JOINTS,
    MAX_SENSORS,
    SHARED_KEYS,
    TWO_HAND_VERSION,
    VERSION_KINDS,
    VERSIONS,
    LogFormatError,
    declared_hand,
)

# The "hands" lists a two-hand header may have (HANDS order, each hand once).
_HAND_LISTS = (("left",), ("right",), ("left", "right"))


def parse_header(line: bytes | None, path: Any) -> dict:
    if line is None:
        raise LogFormatError(path, 1, f"header: longer than {MAX_HEADER_BYTES} bytes (the "
                             "limit for a header line)")
    # utf-8-sig: a BOM, as some Windows editors write, is not part of the magic.
    text = line.decode("utf-8-sig", errors="replace").rstrip("\r")
    if not text.startswith(MAGIC + " "):
        raise LogFormatError(path, 1, f"not a HandSculpt log: expected the header "
                             f"{MAGIC!r} followed by JSON, got {text[:40]!r}")
    try:
        header = json.loads(text[len(MAGIC) + 1:])
    except ValueError as exc:  # JSONDecodeError, and integers past Python's digit limit
        raise LogFormatError(path, 1, f"header: invalid JSON: {exc}") from None
    except RecursionError:
        raise LogFormatError(path, 1, "header: invalid JSON: nested too deeply") from None
    if not isinstance(header, dict):
        raise LogFormatError(path, 1, "header: expected a JSON object")
    version = header.get("version")
    if isinstance(version, bool) or version not in VERSIONS:
        raise LogFormatError(path, 1, f"header: version {short_repr(version)} not supported "
                             f"(this reader knows versions {', '.join(map(str, VERSIONS))})")
    kind = header.get("kind")
    kinds = VERSION_KINDS[version]
    if kind not in kinds:
        raise LogFormatError(path, 1, f"header: kind: expected one of {kinds} (version "
                             f"{version}), got {short_repr(kind)}")
    if version == TWO_HAND_VERSION:
        _check_hands_header(header, path)
        for hand in header["hands"]:
            _check_fields(hand_header(header, hand), path, f"header: hand {hand}: ")
    else:
        _check_fields(header, path, "header: ")
    return header


def _check_fields(header: dict, path: Any, where: str) -> None:
    """The fields the reader relies on, in the header of one hand (`where` starts the message:
    "header: ", or "header: hand left: " for one hand of a two-hand log)."""
    kind = header["kind"]
    for key, types, expected in (("units", (str, type(None)), "a string or null"),
                                 ("layout", (str, type(None)), "a string or null"),
                                 ("calibration", dict, "a JSON object"),
                                 ("hand_model", dict, "a JSON object")):
        if key in header and not isinstance(header[key], types):
            raise LogFormatError(path, 1, f"{where}{key}: expected {expected}, "
                                 f"got {short_repr(header[key])}")
    _check_hand(header, path, where)
    if kind == "angles":
        _check_angles_header(header, path, where)
    elif kind == "tracker":
        station = header.get("station")
        if station is not None and (isinstance(station, bool) or not isinstance(station, int)):
            raise LogFormatError(path, 1, f"{where}station: expected an integer or null, "
                                 f"got {short_repr(station)}")
    else:
        field = "sensors" if kind == "glove" else "joints"
        count = header.get(field)
        most = MAX_SENSORS if kind == "glove" else MAX_JOINTS
        if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= most:
            raise LogFormatError(path, 1, f"{where}{field}: expected a positive integer up to "
                                 f"{most}, got {short_repr(count)}")


def _check_hand(header: dict, path: Any, where: str) -> None:
    """A one-hand header's "hand" and hand_model.handedness, when there, are hand ids that
    agree (format.declared_hand)."""
    try:
        declared_hand(header)
    except ValueError as exc:
        raise LogFormatError(path, 1, f"{where}{exc}") from None


def _check_hands_header(header: dict, path: Any) -> None:
    """A two-hand header: "hands" lists one or both hand ids in HANDS order; "hand_headers",
    when there, holds an object per listed hand with the fields that hand does not share."""
    hands = header.get("hands")
    if not isinstance(hands, list) or tuple(hands) not in _HAND_LISTS:
        raise LogFormatError(path, 1, f"header: hands: expected a list of 'left' and/or 'right' "
                             f"in that order, each once, got {short_repr(hands)}")
    if "hand" in header:
        raise LogFormatError(path, 1, "header: hand: a two-hand log (version 3) names its hands "
                             "in 'hands', not 'hand'")
    own = header.get("hand_headers", {})
    if not isinstance(own, dict) or not set(own) <= set(hands):
        raise LogFormatError(path, 1, f"header: hand_headers: expected an object keyed by the "
                             f"hands {hands}, got {short_repr(own)}")
    for hand, fields in own.items():
        where = f"header: hand_headers.{hand}"
        if not isinstance(fields, dict):
            raise LogFormatError(path, 1, f"{where}: expected a JSON object, got "
                                 f"{short_repr(fields)}")
        shared = [key for key in SHARED_KEYS if key in fields]
        if shared:
            raise LogFormatError(path, 1, f"{where}: {shared[0]}: a field both hands share, "
                                 "set once at the top of the header")


def hand_header(header: dict, hand: str) -> dict:
    """The header of one hand of a two-hand log, as a one-hand log of it would have it: the
    shared fields, then that hand's "hand_headers" entry, and "hand"."""
    out = {key: value for key, value in header.items() if key not in ("hands", "hand_headers")}
    out.update(header.get("hand_headers", {}).get(hand, {}))
    out["hand"] = hand
    return out


def _check_angles_header(header: dict, path: Any, where: str) -> None:
    """An angles log holds the hand model's 22 angles; "sensors_given", when there, lists names
    of hand.SENSOR_NAMES."""
    from ..hand import SENSOR_NAMES

    count = header.get("sensors")
    if count != ANGLES or isinstance(count, bool):
        raise LogFormatError(path, 1, f"{where}sensors: expected {ANGLES} for an angles log, "
                             f"got {short_repr(count)}")
    given = header.get("sensors_given", list(SENSOR_NAMES))
    if not (isinstance(given, list)
            and all(isinstance(name, str) and name in SENSOR_NAMES for name in given)):
        raise LogFormatError(path, 1, f"{where}sensors_given: expected a list of names of "
                             f"hand.SENSOR_NAMES, got {short_repr(given)}")


def short_repr(value: Any) -> str:
    """repr(value) cut to a readable length (a header value may be megabytes long)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10 ** 40:
        return f"a {len(str(abs(value)))}-digit number"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
