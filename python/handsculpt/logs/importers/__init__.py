"""Importers of recordings made by other tools: each reads one file into HSLOG logs in memory.

Every importer follows one interface, `import_FORMAT(path, *, hand=None, split=True, **options)
-> list[GloveLog]`: one log per hand and take. `FORMATS` names them for `handsculpt import`
(`handsculpt.importing` names, pairs and writes what they return). Modules: `csv_table` (CSV
tables), `csv_import` (raw sensor bytes), `angle_map` and `angles_import` (joint angles through
an angle map); for joint recordings `lzstring` (the LZString base64 decoder),
`handedness_check` (HandednessWarning), `joints_import` (what they share: handedness, header,
takes), `leap`, `webxr` (WebXR and OpenXR), `mediapipe`; and `fastrak_capture` (a saved FASTRAK
serial stream).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

__all__ = ["FORMATS", "importer"]

# FORMAT -> (module of this package, function, help). Imported on use, so one importer's
# dependencies never slow or break the others.
FORMATS: dict[str, tuple[str, str, str]] = {
    "csv": ("csv_import", "import_csv_logs", "CSV of raw sensor bytes (columns from --map)"),
    "angles": ("angles_import", "import_angles",
               "CSV of joint angles in deg/rad/raw (an angle map: --map)"),
    "leap": ("leap", "import_leap", "Leap Motion playback (.json, .json.lz)"),
    "webxr": ("webxr", "import_webxr", "WebXR hand joints (25 per hand, JSON)"),
    "openxr": ("webxr", "import_openxr", "OpenXR hand joints (26, JSON)"),
    "mediapipe": ("mediapipe", "import_mediapipe", "MediaPipe hand landmarks (21, CSV or JSON)"),
    "fastrak": ("fastrak_capture", "import_fastrak", "a raw FASTRAK serial capture (wrist poses)"),
}


def importer(fmt: str) -> Callable[..., list]:
    """The import function of a format."""
    try:
        module, function, _ = FORMATS[fmt]
    except KeyError:
        raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}") from None
    return getattr(importlib.import_module(f"{__name__}.{module}"), function)
