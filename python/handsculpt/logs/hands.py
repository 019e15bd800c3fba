"""Two hands in logs: read_hands (the hands of any log), write_hands (a left and a right log as
one two-hand log, HSLOG version 3) and HandsReplay (both hands played back on one clock).

A two-hand log is read into one GloveLog per hand whose header is the one a one-hand log of that
hand would have (`header.hand_header`), so everything that takes a one-hand log (Replay, info,
batch) takes each hand of it. HandsReplay is a Replay per hand: each hand keeps its own bone
lengths, hand model, calibration and clamping to its own first and last sample.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from ..hands import HANDS, check_hands
from .format import SHARED_KEYS, GloveLog, LogFormatError, declared_hand
from .reader import read_file
from .replay import FRAME_CHUNK, Replay, ReplayFrame
from .writer import RESERVED_KEYS, WRITE_METHOD, LogWriter, write_log, write_whole

__all__ = ["HandsReplay", "read_hands", "write_hands"]

# The header fields both hands of a two-hand log must have alike (with the sensor or joint
# count): they decide how every line is read and what its times count.
_ALIKE = ("kind", "units", "clock", "layout")
# LogWriter options that are header fields of the same name, taken from the logs' headers when
# both hands have the same value (else each hand has its own, in hand_headers).
_WRITER_FIELDS = ("device", "rate_hz", "calibration", "hand_model", "sensors_given", "station")


def read_hands(path: str | os.PathLike, on_error: str = "raise") -> dict[str, GloveLog]:
    """The hands of any HSLOG file, {hand: GloveLog} in HANDS order: a one-hand log gives
    {its hand: log} (`GloveLog.hand`: the header's "hand", else its hand model's handedness,
    else "right"), a two-hand log each hand it lists, with that hand's header. on_error and the
    warnings as read_log's; each hand's skipped lines are the file's."""
    logs = read_file(path, on_error, stacklevel=3)
    if None in logs:
        log = logs[None]
        return {log.hand: log}
    return logs


def _named_hand(log: GloveLog, hand: str, where: str) -> GloveLog:
    """The log as the `hand` hand's: unchanged when its header names that hand, a copy whose
    header names it when the header names none (old logs: the caller says which hand);
    ValueError naming `where` when the header names the other hand."""
    try:
        declared = declared_hand(log.header)
    except ValueError as exc:
        raise LogFormatError(log.path or where, None, f"header: {exc}") from None
    if declared == hand:
        return log
    if declared is not None:
        raise ValueError(f"{log.path or where}: given as the {hand} hand, but its header says "
                         f"it is the {declared} hand")
    return dataclasses.replace(log, header={**log.header, "hand": hand})


def write_hands(logs: Mapping[str, GloveLog], path: str | os.PathLike, *,
                overwrite: bool = False) -> None:
    """Writes {hand: GloveLog} as one log: a two-hand log (version 3) for both hands, a one-hand
    log (version 1 or 2, header "hand") for one. A log whose header names no hand is taken as the
    hand it is given as; one that names the other hand is refused (ValueError).

    Both hands must have the same kind, units, clock, layout and sensor or joint count (they decide
    how each line is read); header fields the two have alike are written once, the others in
    `hand_headers`, so read_hands gives back each hand's header (but for version and created).
    Lines interleave in time order; at equal times the left hand's first. The file is written
    atomically (writer.write_whole), as write_log writes."""
    hands = check_hands(list(logs))
    given = {hand: _named_hand(logs[hand], hand, f"logs[{hand!r}]") for hand in hands}
    if len(hands) == 1:
        write_log(given[hands[0]], path, overwrite=overwrite)
        return
    left, right = (given[hand] for hand in HANDS)
    for key in _ALIKE:
        if left.header.get(key) != right.header.get(key):
            raise ValueError(f"{key}: the left log has {left.header.get(key)!r:.40}, the right "
                             f"{right.header.get(key)!r:.40}; a two-hand log needs one for both")
    kind = left.kind
    data = {hand: {"glove": log.raw, "joints": log.joints, "angles": log.angles}.get(kind)
            for hand, log in given.items()}
    if kind != "tracker" and data["left"].shape[1:] != data["right"].shape[1:]:
        field = "sensors" if kind == "glove" else "joints"
        raise ValueError(f"{field}: the left log has {data['left'].shape[1]}, the right "
                         f"{data['right'].shape[1]}; a two-hand log needs one count for both")
    options, hand_headers = _split_headers(left.header, right.header, kind)
    options.update(kind=kind, units=left.header.get("units") or "cm",
                   clock=left.header.get("clock") or "monotonic")
    if kind == "glove":
        options["sensors"] = data["left"].shape[1]
    elif kind == "joints":
        options.update(joints=data["left"].shape[1], layout=left.header.get("layout"))
    order = _interleave([given[hand].times for hand in HANDS])

    def fill(writer: LogWriter) -> None:
        append = getattr(writer, WRITE_METHOD[kind])
        for which, i in order:
            hand = HANDS[which]
            log = given[hand]
            pose = (log.position[i], log.orientation[i]) if log.has_pose[i] else (None, None)
            if kind == "tracker":
                writer.write_pose(log.times[i], *pose, hand=hand)
            else:
                append(log.times[i], data[hand][i], *pose, hand=hand)

    write_whole(path, fill, overwrite=overwrite, hands=HANDS, hand_headers=hand_headers,
                **options)


def _split_headers(left: dict, right: dict, kind: str) -> tuple[dict[str, Any], dict[str, dict]]:
    """(LogWriter options with `extra`, hand_headers) from the two hands' headers: a field both
    have alike is written once, one they differ in (or only one has) per hand. As in write_log,
    sensors_given is only an angles log's and station only a tracker log's."""
    ignored = {"angles": {"station"}, "tracker": {"sensors_given"}}.get(
        kind, {"station", "sensors_given"})
    options: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    own: dict[str, dict] = {"left": {}, "right": {}}
    for key in dict.fromkeys([*left, *right]):
        if key in SHARED_KEYS or key in ignored or (key in RESERVED_KEYS
                                                     and key not in _WRITER_FIELDS):
            continue
        if key in left and key in right and left[key] == right[key]:
            (options if key in _WRITER_FIELDS else extra)[key] = left[key]
            continue
        for hand, header in (("left", left), ("right", right)):
            if key in header:
                own[hand][key] = header[key]
    options["extra"] = extra
    return options, {hand: fields for hand, fields in own.items() if fields}


def _interleave(times: Sequence[np.ndarray]) -> list[tuple[int, int]]:
    """(which log, row) of every sample of logs with these times, in time order; at equal times
    the earlier log's first, and each log's own rows in their order."""
    which = np.concatenate([np.full(len(t), k) for k, t in enumerate(times)])
    rows = np.concatenate([np.arange(len(t)) for t in times])
    every = np.concatenate(list(times))
    order = np.lexsort((rows, which, every))
    return list(zip(which[order].tolist(), rows[order].tolist()))


# --------------------------------------------------------------------------------------------------
# Replay


def _source_name(item: Any) -> str:
    return (item.path or "log") if isinstance(item, GloveLog) else os.fspath(item)


def _read_any(item: Any) -> dict[str, GloveLog]:
    """{hand: log} of a path or a GloveLog."""
    if isinstance(item, GloveLog):
        return {item.hand: item}
    return read_hands(item)


def _logs_of(source: Any) -> dict[str, GloveLog]:
    """{hand: GloveLog} in HANDS order from HandsReplay's source (see there)."""
    if isinstance(source, (str, os.PathLike, GloveLog)):
        logs = _read_any(source)
        empty = [hand for hand, log in logs.items() if len(log) == 0]
        if len(empty) < len(logs):       # a hand a two-hand log never saw is left out
            logs = {hand: log for hand, log in logs.items() if hand not in empty}
        return logs
    if isinstance(source, Mapping):
        hands = check_hands(list(source))
        out = {}
        for hand in hands:
            item = source[hand]
            if isinstance(item, GloveLog):
                out[hand] = _named_hand(item, hand, f"source[{hand!r}]")
                continue
            found = read_hands(item)
            if hand in found:
                out[hand] = found[hand]
            elif len(found) == 1:
                out[hand] = _named_hand(next(iter(found.values())), hand, os.fspath(item))
            else:
                raise ValueError(f"{os.fspath(item)}: holds no {hand} hand")
        return out
    if isinstance(source, Sequence) and not isinstance(source, (bytes, bytearray)):
        out, where = {}, {}
        for item in source:
            for hand, log in _read_any(item).items():
                if hand in out:
                    raise ValueError(
                        f"{where[hand]} and {_source_name(item)} are both {hand}-hand logs: a "
                        f"HandsReplay needs a left and a right (a log whose header names no hand "
                        f"is a right hand's; pass {{'left': ..., 'right': ...}} to say which is "
                        f"which)")
                out[hand], where[hand] = log, _source_name(item)
        if not out:
            raise ValueError("source: no logs given")
        return {hand: out[hand] for hand in HANDS if hand in out}
    raise TypeError(f"source: expected a path, a sequence of paths or a mapping {{hand: path or "
                    f"GloveLog}}, got {type(source).__name__}")


class HandsReplay:
    """Plays the hands of one or two logs back on one clock.

    source: a path (a one- or two-hand log; a hand a two-hand log has no sample of is left out),
    a GloveLog, a sequence of paths or GloveLogs (a left and a right log: a ValueError naming
    both files where they are the same hand), or a mapping {hand: path or GloveLog} (a one-hand
    log whose header names no hand is taken as the hand it is given as; one naming the other hand
    is refused; a two-hand log gives that hand). Each hand is a Replay of its own (`replays`):
    its own hand model, calibration, bone lengths, and times clamped to its own first and last
    sample, so a hand holds still before it starts and after it ends.
    """

    def __init__(self, source: Any):
        self.replays: dict[str, Replay] = {hand: Replay(log)
                                           for hand, log in _logs_of(source).items()}
        self.hands: tuple[str, ...] = tuple(self.replays)

    @property
    def logs(self) -> dict[str, GloveLog]:
        return {hand: replay.log for hand, replay in self.replays.items()}

    @property
    def start(self) -> float:
        """The first sample of either hand."""
        return min(replay.start for replay in self.replays.values())

    @property
    def end(self) -> float:
        """The last sample of either hand."""
        return max(replay.end for replay in self.replays.values())

    @property
    def duration(self) -> float:
        return self.end - self.start

    def _replay(self, hand: str) -> Replay:
        try:
            return self.replays[hand]
        except KeyError:
            raise ValueError(f"hand: expected one of {self.hands}, got {hand!r:.40}") from None

    def hand_model(self, hand: str, model=None, calibration=None):
        """(HandModel, Calibration or None) of one hand, as Replay.hand: the given ones, else
        its log's header's, else the defaults for that hand."""
        return self._replay(hand).hand(model, calibration)

    def at(self, t: float) -> dict[str, ReplayFrame]:
        """Each hand's interpolated state at time t (clamped to that hand's samples)."""
        return {hand: replay.at(t) for hand, replay in self.replays.items()}

    def grids_at(self, times, *, models: Mapping[str, Any] | None = None
                 ) -> dict[str, np.ndarray]:
        """{hand: (m, 5, 5, 3) hand grids in mm} at the times (m,), each as Replay.grids_at
        (clamped to that hand's samples); models: {hand: HandModel} in place of the logs'."""
        models = dict(models or {})
        unknown = set(models) - set(self.hands)
        if unknown:
            raise ValueError(f"models: no hand {sorted(unknown)[0]!r:.40} in this replay "
                             f"(hands {self.hands})")
        return {hand: replay.grids_at(times, model=models.get(hand))
                for hand, replay in self.replays.items()}

    def grids(self, rate_hz: float, start: float | None = None, end: float | None = None, *,
              models: Mapping[str, Any] | None = None
              ) -> Iterator[tuple[float, dict[str, np.ndarray]]]:
        """(time, {hand: (5, 5, 3) grid in mm}) at rate_hz from start to end (default: the
        span of both hands), computed in vectorised chunks: the two-hand iterator for batch."""
        first, count = next(iter(self.replays.values()))._span(
            rate_hz, self.start if start is None else start, self.end if end is None else end)
        for chunk in range(0, count, FRAME_CHUNK):
            ts = first + np.arange(chunk, min(chunk + FRAME_CHUNK, count)) / rate_hz
            grids = self.grids_at(ts, models=models)
            for j, t in enumerate(ts):
                yield float(t), {hand: grid[j] for hand, grid in grids.items()}
