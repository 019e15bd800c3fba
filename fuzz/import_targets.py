"""Fuzz targets for the recording importers (issue 11): the LZString decoder, Leap playback, WebXR
and OpenXR JSON, MediaPipe CSV and JSON, angle maps and the angles CSV they read, CSV column maps.

Each target writes the bytes to a scratch file and imports it with several option sets. Only
LogFormatError may escape an importer (the options are fixed and valid, so their ValueError is
never the input's fault), and only LZStringError the decoder. What the importers promise (the
importer interface in logs/importers/joints_import.py and angles_import.py) is checked on every result:
one log per hand and take, left hands first, each of one take whose times never decrease, finite
joints of the layout's shape, handedness left or right, finite angles within the log limit.
`fuzz/targets.py` adds these to TARGETS.
"""

from __future__ import annotations

import numpy as np
from handsculpt import logs
from handsculpt.joint_layouts import LAYOUT_JOINTS
from handsculpt.logs.importers import angles_import, leap, lzstring, mediapipe, webxr
from handsculpt.rotations import MAX_COORDINATE

from fuzz.checks import Target, check, check_log, check_times, scratch, warnings_policy
from fuzz.lzcompress import compress_to_base64

_SOURCES = ("data", "declared", "geometry", "default")


def _check_takes(result: list[logs.GloveLog], what: str, split: bool) -> None:
    """The importer interface on a list of logs: hands ordered left first, takes numbered 1..n
    within each hand's run, one take per log (split=False: every log is a whole recording)."""
    check(isinstance(result, list) and len(result) >= 1, f"{what}: no logs and no error")
    hands = [log.header.get("hand_model", {}).get("handedness") for log in result]
    check(all(h in ("left", "right") for h in hands), f"{what}: handedness {hands!r}")
    check(hands == sorted(hands), f"{what}: logs not ordered left first: {hands!r}")
    for log in result:
        head = log.header
        check_times(log.times, what)
        check(len(log) >= 1, f"{what}: an empty log")
        check(head.get("handedness_source") in _SOURCES,
              f"{what}: handedness_source {head.get('handedness_source')!r}")
        check(isinstance(head.get("take"), int) and 1 <= head["take"] <= head.get("takes", 0),
              f"{what}: take {head.get('take')!r} of {head.get('takes')!r}")
        check(split or head["takes"] == 1, f"{what}: split=False gave take {head['take']} of "
              f"{head['takes']}")


def _check_joints(result: list[logs.GloveLog], layout: str, what: str, split: bool) -> None:
    _check_takes(result, what, split)
    for log in result:
        check(log.kind == "joints" and log.layout == layout, f"{what}: a {log.kind} log of "
              f"layout {log.layout!r}, expected joints in {layout}")
        check(log.joints.shape == (len(log), LAYOUT_JOINTS[layout], 3),
              f"{what}: joints of shape {log.joints.shape}")
        check(bool(np.all(np.abs(log.joints) <= MAX_COORDINATE)),
              f"{what}: joints not finite or beyond ±{MAX_COORDINATE:g}")
        check_log(log, what)


def _imports(path, importer, layout: str, option_sets) -> None:
    """`importer(path, **options)` for each option set: a LogFormatError, or joints logs that keep
    the interface."""
    for options in option_sets:
        what = f"{importer.__name__}({options})"
        try:
            result = importer(path, **options)
        except logs.LogFormatError:
            continue
        _check_joints(result, layout, what, options.get("split", True))


# --------------------------------------------------------------------------------------------------
# LZString and Leap

# The most code units the lzstring target lets the decoder make of one input: lz-string's output
# grows at most quadratically in its input (each code names a string one longer than the one
# before); an input of max_len characters stays far below this, unless a bound is missing.
_LZ_MAX_OUTPUT = 1 << 22
# A small cap the decoder is run with as well: past it, an error; below it, the same text.
_LZ_CAP = 1000


@warnings_policy
def fuzz_lzstring(data: bytes) -> None:
    """decompress_from_base64 on the bytes as text (each byte one character), and a round trip:
    the bytes as UTF-8 text through fuzz/lzcompress.py's compressor and back unchanged."""
    text = data.decode("latin-1")
    try:
        out = lzstring.decompress_from_base64(text)
    except lzstring.LZStringError:
        out = ""
    check(isinstance(out, str) and len(out) <= _LZ_MAX_OUTPUT,
          f"decompress_from_base64 made {len(out)} characters of {len(text)}")
    try:                                # the cap holds wherever it is set
        capped = lzstring.decompress_from_base64(text, max_length=_LZ_CAP)
    except lzstring.LZStringError:
        capped = out[:_LZ_CAP]
    check(capped == out[:_LZ_CAP], f"max_length={_LZ_CAP} gave {len(capped)} characters, "
          f"not the first {_LZ_CAP} of {len(out)} (or an error)")
    plain = data.decode("utf-8", "replace")
    back = lzstring.decompress_from_base64(compress_to_base64(plain))
    check(back == plain, f"round trip changed the text: {plain[:40]!r} -> {back[:40]!r}")


_LEAP_OPTIONS = ({}, {"hand": "left", "split": False})


@warnings_policy
def fuzz_leap(data: bytes) -> None:
    """import_leap on the bytes as a playback file (plain JSON, or LZString text as the fuzzer made
    it); bytes that are JSON text are imported again compressed (`.json.lz`), and must give the
    same logs."""
    path = scratch("input.json")
    path.write_bytes(data)
    _imports(path, leap.import_leap, "mediapipe21", _LEAP_OPTIONS)
    if data.lstrip()[:1] not in (b"{", b"["):
        return
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return
    packed = scratch("input.json.lz")
    packed.write_text(compress_to_base64(text.lstrip()), encoding="ascii")
    for options in _LEAP_OPTIONS:
        try:
            plain = leap.import_leap(path, **options)
        except logs.LogFormatError as exc:
            plain = exc.reason
        try:
            lz = leap.import_leap(packed, **options)
        except logs.LogFormatError as exc:
            lz = exc.reason
        if isinstance(plain, str) or isinstance(lz, str):
            check(isinstance(plain, str) and isinstance(lz, str),
                  f"import_leap({options}): plain {plain!r:.80}, compressed {lz!r:.80}")
            continue
        check(len(plain) == len(lz) and all(
            np.array_equal(a.joints, b.joints) and np.array_equal(a.times, b.times)
            for a, b in zip(plain, lz)), f"import_leap({options}): .json.lz differs from .json")


# --------------------------------------------------------------------------------------------------
# WebXR / OpenXR, MediaPipe

_WEBXR_OPTIONS = ({}, {"hand": "left", "split": False}, {"times": "recorded"},
                  {"units": "m", "times": "index", "rate_hz": 90.0})


@warnings_policy
def fuzz_webxr(data: bytes) -> None:
    """import_webxr (each option set) and import_openxr on the bytes as a JSON file."""
    path = scratch("input.json")
    path.write_bytes(data)
    _imports(path, webxr.import_webxr, "openxr26", _WEBXR_OPTIONS)
    _imports(path, webxr.import_openxr, "openxr26", ({"hand": "right"},))


_MEDIAPIPE_JSON_OPTIONS = ({}, {"hand": "left", "split": False},
                           {"coordinates": "image", "mirrored": False, "rate_hz": 25.0},
                           {"coordinates": "image", "image_size": (640, 480)})


@warnings_policy
def fuzz_mediapipe_json(data: bytes) -> None:
    """import_mediapipe on the bytes as a JSON file of frames, world and image landmarks."""
    path = scratch("input.json")
    path.write_bytes(data)
    _imports(path, mediapipe.import_mediapipe, "mediapipe21", _MEDIAPIPE_JSON_OPTIONS)


_MEDIAPIPE_CSV_OPTIONS = ({}, {"hand": "right", "split": False, "time_scale": 0.001},
                          {"coordinates": "image", "image_size": (1280, 720), "mirrored": False})


@warnings_policy
def fuzz_mediapipe_csv(data: bytes) -> None:
    """import_mediapipe on the bytes as a landmark CSV file."""
    path = scratch("input.csv")
    path.write_bytes(data)
    _imports(path, mediapipe.import_mediapipe, "mediapipe21", _MEDIAPIPE_CSV_OPTIONS)


# --------------------------------------------------------------------------------------------------
# Angle maps and CSV column maps

# The fixed map the fuzzed CSVs are read with: every kind of sensor spec, a pose, raw units.
ANGLE_MAP = (b'{"time": "t", "time_scale": 0.001, "units": "rad", "device": "fuzz",\n'
             b' "sensors": {"index_mcp": "-IMCP", "index_pip": {"column": "IPIJ", "scale": 0.5,'
             b' "offset": 5},\n  "middle_index_abduction": {"sum": {"MAbd": 1, "IAbd": -1},'
             b' "units": "deg"},\n  "thumb_abduction": {"column": "TAbd", "units": "raw"}},\n'
             b' "quaternion": ["qw", "qx", "qy", "qz"], "position": ["x", "y", "z"],'
             b' "position_scale": 0.1}\n')
# The fixed CSV the fuzzed maps read: the columns ANGLE_MAP names and a few more.
ANGLES_CSV = (b"t,IMCP,IPIJ,MAbd,IAbd,TAbd,qw,qx,qy,qz,x,y,z,s0,s1\n"
              b"0,0.1,0.2,10,3,100,1,0,0,0,10,20,30,5,250\n"
              b"5,-0.1,0.25,12,4,90,,,,,,,,7,252\n"
              b"10,0.2,0.3,11,3,120,0.5,0.5,0.5,0.5,11,21,31,6,251\n"
              b"2,0.3,0.3,11,3,120,0,1,0,0,12,22,32,6,251\n")


def _check_angle_logs(result: list[logs.GloveLog], what: str, split: bool, kind: str) -> None:
    _check_takes(result, what, split)
    for log in result:
        check(log.kind == kind, f"{what}: a {log.kind} log, expected {kind}")
        check(isinstance(log.header.get("range_warnings"), list), f"{what}: range_warnings "
              f"{log.header.get('range_warnings')!r}")
        check_log(log, what)


def _angles(csv_path, map_path) -> None:
    for split in (True, False):
        what = f"import_angles(split={split})"
        try:
            result = angles_import.import_angles(csv_path, map_path, split=split)
        except logs.LogFormatError:
            continue
        _check_angle_logs(result, what, split, "angles")


@warnings_policy
def fuzz_angles(data: bytes) -> None:
    """import_angles on the bytes as a CSV read through ANGLE_MAP, then on ANGLES_CSV through the
    bytes as an angle map; and import_csv_logs on ANGLES_CSV through the bytes as a CSV column
    map (load_csv_columns)."""
    fixed_map, fixed_csv = scratch("fixed-map.json"), scratch("fixed.csv")
    fixed_map.write_bytes(ANGLE_MAP)
    fixed_csv.write_bytes(ANGLES_CSV)
    path = scratch("input.csv")
    path.write_bytes(data)
    _angles(path, fixed_map)
    path = scratch("input-map.json")
    path.write_bytes(data)
    _angles(fixed_csv, path)
    try:
        result = logs.import_csv_logs(fixed_csv, map=path, split=False)
    except logs.LogFormatError:
        return
    _check_angle_logs(result, "import_csv_logs", False, "glove")


IMPORT_TARGETS = (
    Target("lzstring", fuzz_lzstring, 2048),
    Target("leap", fuzz_leap, 8192),
    Target("webxr", fuzz_webxr, 4096),
    Target("mediapipe_json", fuzz_mediapipe_json, 4096),
    Target("mediapipe_csv", fuzz_mediapipe_csv, 4096),
    Target("angles", fuzz_angles, 2048),
)

__all__ = ["ANGLES_CSV", "ANGLE_MAP", "IMPORT_TARGETS"]
