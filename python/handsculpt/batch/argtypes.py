"""Argument types the batch commands share (`handsculpt batch`, `handsculpt worker`): argparse
types that refuse what is not a number of the kind, with the text given."""

from __future__ import annotations

import argparse
import math

__all__ = ["gigabytes", "number", "positive_int"]


def number(text: str) -> float:
    """A finite number (argparse type); ranges are BatchSettings' to check."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """A positive integer (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def gigabytes(text: str) -> float:
    """A positive size in GB (argparse type)."""
    value = number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive size in GB, got {text!r}")
    return value
