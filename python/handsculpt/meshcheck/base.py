"""What the parts of batch's mesh check (`meshcheck`) share: the error, float32's range, chunk
sizes and numpy's number parser."""

from __future__ import annotations

import math
import warnings

import numpy as np

__all__ = ["CHUNK", "FLOAT32_MAX", "MeshFileError", "numbers_of", "shown"]

FLOAT32_MAX = float(np.finfo(np.float32).max)
# Records (or lines) read at a time: the memory a check needs stays bounded whatever a header
# claims.
CHUNK = 1 << 16


class MeshFileError(ValueError):
    """A mesh file Blender would import wrong: one line, without the file's name (the caller
    adds it)."""


def numbers_of(text: bytes) -> np.ndarray | None:
    """The whitespace-separated numbers of text as float64, or None where a word is not a
    number (numpy's parser, in C)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return np.fromstring(text, sep=" ")
        except (DeprecationWarning, ValueError):
            return None


def shown(value: float) -> str:
    """A coordinate refused as not finite, as the message shows it."""
    if math.isfinite(value):
        return f"{value:g}, beyond float32 (Blender keeps float32)"
    return repr(float(value))
