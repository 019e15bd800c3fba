"""What `handsculpt import` checks of the logs an importer made before it writes them: the
results that would be wrong without any error, each a warning naming the file (`--strict`: an
error, exit 1).

- The hand's size: a joints log whose median hand size (`loginfo.hand_size`, knuckle to tip per
  finger against the hand model's average adult) is outside `loginfo.ADULT_SCALE` (0.75 to 1.25
  x, the range `handsculpt info` calls adult) is a units mistake, or not a hand: `webxr --units
  m` on millimetre data makes a hand 1000 x too large.
- The clock: samples that all have one time make a log that lasts 0 s; a clock that runs
  backwards makes a take of each sample (a time below the one before starts a take). Both are
  named with the count of takes they make: a clock where at least half of the takes (and more
  than one) are a single sample counts as running backwards.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from typing import Any

__all__ = ["ImplausibleError", "ImplausibleWarning", "check_import", "clock_problems",
           "size_problem"]


class ImplausibleWarning(UserWarning):
    """An imported log that reads but is probably wrong (its hand's size, its clock)."""


class ImplausibleError(ValueError):
    """With --strict: an imported log refused for what ImplausibleWarning would say."""


def size_problem(log: Any) -> str | None:
    """What is wrong with the hand size of one log (see the module docstring), or None."""
    from .loginfo import ADULT_SCALE, hand_size

    size = hand_size(log)
    if size is None:
        return None
    lo, hi = ADULT_SCALE
    factor = size["size"]
    if lo <= factor <= hi:
        return None
    return (f"the {log.hand} hand is {factor:.3g} x the average adult's size (adult: {lo:g} to "
            f"{hi:g} x; units {log.units}): are the units right (--units)?")


def clock_problems(logs: Sequence[Any]) -> list[str]:
    """What is wrong with the clock of one input's logs (all the takes of each hand), or []."""
    problems = []
    hands: dict[tuple[str, str], list[Any]] = {}
    for log in logs:
        hands.setdefault((log.kind, log.hand), []).append(log)
    for (kind, hand), takes in hands.items():
        whose = "tracker samples" if kind == "tracker" else f"{hand} hand's samples"
        counts = [len(take) for take in takes]
        total = sum(counts)
        first = takes[0].times[0] if counts[0] else None
        if total > 1 and all((take.times == first).all() for take in takes):
            every = f"{total} tracker samples" if kind == "tracker" else \
                f"{total} samples of the {hand} hand"
            problems.append(f"all {every} have the same time "
                            f"({float(takes[0].times[0])!r} s): {len(takes)} take"
                            f"{'' if len(takes) == 1 else 's'} lasting 0 s")
            continue
        single = counts.count(1)
        if len(takes) > 1 and 2 * single >= len(takes):
            problems.append(f"the clock of the {whose} runs backwards: it makes {len(takes)} "
                            f"takes, {single} of them a single sample")
    return problems


def check_import(path: str | os.PathLike, logs: Sequence[Any], *, strict: bool = False) -> None:
    """Warns ImplausibleWarning for each problem of one input's logs (size, clock), each naming
    the file; with strict, raises ImplausibleError for the first instead."""
    problems = clock_problems(logs)
    for log in logs:
        problem = size_problem(log)
        if problem and problem not in problems:
            problems.append(problem)
    for problem in problems:
        if strict:
            raise ImplausibleError(f"{path}: {problem} (refused: --strict)")
        warnings.warn(f"{path}: {problem}", ImplausibleWarning, stacklevel=2)
