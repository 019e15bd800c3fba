"""Batch hands: the hands of a job (one log, a two-hand log, or a left and a right log), their
bind and the deformation of every frame by them.

A job has one hand or two. Its logs are read into one Replay per hand (JobHands): a one-hand log
gives its hand, a two-hand log (logs.read_hands) both, and --pair joins a left and a right log
named STEM.left.EXT and STEM.right.EXT (pair_logs) into one job named STEM. The range runs over
the union of the hands' spans; each hand holds its first / last pose outside its own (Replay's
clamping); hands whose spans do not overlap are refused, naming both files.

Each hand is bound at the bind time to its own grid as the add-on binds it (bind_hand, through
hsb.bind_object(hand=): its own centre Empty placed on its own palm normal at d_c, the binding in
the object's local space), and
HandFrames deforms every frame with handsculpt.two_hands.TwoHandBinding: with one hand that is
hs.deform itself, so a one-hand job writes the same bytes as before; with two, each hand's
offsets combined by the blend rule (--blend-rule: distance, border or sum). The earlier method
(§2) stays one-hand.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .mesh import BatchError, UsageError
from ..logs.format import check_regular, declared_hand
from ..two_hands import HANDS, RULES, TwoHandBinding

__all__ = ["HANDS", "RULES", "HandFrames", "JobHands", "bind_hand", "log_stem", "pair_logs",
           "read_job_hands"]

# Log file suffixes a job's name drops (take1.hslog.gz -> take1).
LOG_SUFFIXES = (".gz", ".hslog", ".log", ".txt")


def log_stem(path: str) -> str:
    """The file name without its log suffixes: 'take1' for take1.hslog.gz."""
    name = Path(path).name
    for suffix in LOG_SUFFIXES:
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
    return name or "log"


def _hand_of_name(path: str) -> tuple[str, str | None]:
    """(stem, hand) of a --pair file name: ('take', 'left') for take.left.hslog; (stem, None)
    for a name without .left / .right before its suffixes."""
    stem = log_stem(path)
    for hand in HANDS:
        if stem.lower().endswith("." + hand):
            return stem[: -len(hand) - 1] or "log", hand
    return stem, None


def pair_logs(paths: Sequence[str | os.PathLike]) -> list[tuple[str, tuple[str, ...]]]:
    """--pair: the logs as jobs, [(stem, files)]: STEM.left.EXT and STEM.right.EXT (in the same
    folder) one job (files left, right), any other log one of its own (files (path,)), in the
    order of each job's first file. ValueError naming the file for a .left / .right log whose
    partner is not among paths, or a hand of a stem given twice."""
    jobs: dict[tuple[str, str], dict[str, str]] = {}
    order: list[tuple[str, str] | str] = []
    for path in map(str, paths):
        stem, hand = _hand_of_name(path)
        if hand is None:
            order.append(path)
            continue
        key = (str(Path(path).absolute().parent), stem)
        given = jobs.setdefault(key, {})
        if not given:
            order.append(key)
        if hand in given:
            raise ValueError(f"{path}: the {hand} hand of {stem!r} is given twice (also "
                             f"{given[hand]})")
        given[hand] = path
    out = []
    for item in order:
        if isinstance(item, str):
            out.append((log_stem(item), (item,)))
            continue
        given = jobs[item]
        missing = [h for h in HANDS if h not in given]
        if missing:
            (hand, path), = given.items()
            raise ValueError(f"{path}: --pair found no {missing[0]} log beside it (expected "
                             f"{item[1]}.{missing[0]} with a log suffix among the logs given)")
        out.append((item[1], tuple(given[h] for h in HANDS)))
    return out


class JobHands:
    """The hands of one job: logs.HandsReplay of its logs ({hand: GloveLog}), the file each hand
    came from, each hand's model and calibration (from its log's header, as Replay.hand), and the
    span of the job (the union of the hands')."""

    def __init__(self, logs: dict, files: dict[str, str]):
        from ..logs import HandsReplay  # noqa: PLC0415

        self.replay = HandsReplay(logs)
        self.hands = self.replay.hands
        self.replays = self.replay.replays
        self.files = {h: files[h] for h in self.hands}
        self.models, self.calibrations = {}, {}
        for h in self.hands:
            self.models[h], self.calibrations[h] = self.replay.hand_model(h)

    @property
    def start(self) -> float:
        return self.replay.start

    @property
    def end(self) -> float:
        return self.replay.end

    def grids_at(self, times) -> dict[str, np.ndarray]:
        """{hand: (m, 5, 5, 3) grids in mm} at the times, each hand as a one-hand job's
        (Replay.grids_at with its model and calibration, read from its header once; clamped to
        its own samples)."""
        return {h: r.grids_at(times, model=self.models[h], calibration=self.calibrations[h])
                for h, r in self.replays.items()}

    def label(self) -> str:
        """'left + right (a.left.hslog, a.right.hslog)' for the job's summary; '' for one
        hand (whose summary stays as it was)."""
        if len(self.hands) < 2:
            return ""
        files = dict.fromkeys(Path(f).name for f in self.files.values())
        return f"hands {' + '.join(self.hands)} ({', '.join(files)})"

    def check_overlap(self) -> None:
        """BatchError naming both hands' files and spans where the spans do not overlap: the
        hands would never move together, and one of them would hold still the whole time."""
        if len(self.hands) < 2:
            return
        spans = {h: (r.start, r.end) for h, r in self.replays.items()}
        if max(s for s, _ in spans.values()) <= min(e for _, e in spans.values()):
            return
        parts = [f"the {h} hand's {self.files[h]} spans t = {s:g} .. {e:g} s"
                 for h, (s, e) in spans.items()]
        raise BatchError(f"{' and '.join(parts)}: they do not overlap, so the two hands never "
                         "move together; pair logs recorded at the same time")

    def range_cause(self, job, start: float, end: float, cause: Callable) -> str:
        """What makes the job's range long: cause (batch's one-hand explanation) as it is for
        one hand; for two, said for each hand with its file (lines only where the file is that
        hand's alone: a two-hand log's lines interleave both hands' samples)."""
        if len(self.hands) == 1:
            (h, replay), = self.replays.items()
            return cause(job, replay, start, end)
        own = len(set(self.files.values())) == len(self.files)
        return " ".join(
            f"The {h} hand: " + cause(dataclasses.replace(job, log=self.files[h]), r, start, end,
                                      lines=own)
            for h, r in self.replays.items())


def _read(read: Callable, path: str) -> tuple[dict, list[str]]:
    """read(path) with its warnings (a truncated log) returned as messages, not raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        found = read(path)
    return found, [str(w.message) for w in caught]


def _read_hands(path: str) -> dict:
    """{hand: GloveLog} of any log (logs.read_hands)."""
    from ..logs import read_hands  # noqa: PLC0415

    return read_hands(path)


def _pair_side(found: dict, want: str, path: str, partner: str) -> dict:
    """{want: GloveLog} of a --pair file found holding found ({hand: GloveLog}), named as the
    want hand beside partner; UsageError naming the file (and partner where it helps) for a
    two-hand log (one side of a pair must be one hand: --pair would drop the other), a tracker
    log (wrist poses: no hand at all), or a log whose header names the other hand."""
    if len(found) > 1:
        raise UsageError("--pair", f"{path}: a two-hand log (hands {' and '.join(found)}), "
                         f"named as the {want} hand of a pair with {partner}: one side of a "
                         f"pair holds one hand, and --pair would drop its other; give it "
                         f"without --pair, or its {want} hand alone in a log of its own")
    (hand, glove_log), = found.items()
    if glove_log.kind == "tracker":
        raise UsageError("--pair", f"{path}: a tracker log (wrist poses only) has no hand, "
                         f"so it cannot be the {want} hand of a pair with {partner}; pair a "
                         f"glove, angles or joints log of that hand")
    if hand != want and declared_hand(glove_log.header) is not None:
        raise UsageError("--pair", f"{path}: paired as the {want} hand with {partner} "
                         f"(--pair, by its name), but its header says it is the {hand} hand")
    return {want: glove_log}


def read_job_hands(log: str, right_log: str | None = None) -> tuple[JobHands, list[str]]:
    """The job's hands and the logs' warnings: log alone (its hand, or both hands of a two-hand
    log; a hand a two-hand log has no sample of is left out), or log the left hand's and
    right_log the right's (--pair: each file one hand, whose header names that hand or none:
    _pair_side). BatchError naming the file for a missing or empty log; UsageError (the run
    refused, exit status 2) for a --pair file that is a two-hand or a tracker log, or the
    other hand's."""
    given = {"left": log, "right": right_log} if right_log is not None else {None: log}
    logs, files, messages = {}, {}, []
    for want, path in given.items():
        check_regular(path)              # a FIFO or a device: refused, never read
        if not Path(path).is_file():
            raise BatchError(f"{path}: no such log file")
        found, notes = _read(_read_hands, path)
        messages += notes
        if want is None:
            seen = {h: g for h, g in found.items() if len(g)}
            if not seen:
                raise BatchError(f"{path}: the log has no samples")
            found = seen
        else:
            found = _pair_side(found, want, path, right_log if want == "left" else log)
        for hand, glove_log in found.items():
            if len(glove_log) == 0:
                raise BatchError(f"{path}: the log has no samples")
            logs[hand], files[hand] = glove_log, path
    hands = JobHands(logs, files)
    hands.check_overlap()
    return hands, messages


def bind_hand(obj, anchor, grid5_mm, settings, palm_sign: float, hand: str | None = None,
              rule: str | None = None):
    """obj bound to one hand at its bind grid, as the add-on binds (P_c placed on the palm
    normal at d_c first, except for the earlier method): the one call into the Blender library
    for a bind. hand None (a one-hand job): the library's one-hand bind, exactly as batch bound
    before two hands; "left" / "right": that hand's own centre Empty and binding, keeping the
    other hand's (hsb.bind_object(hand=)), so the object ends bound to both, with the blend
    rule. Returns the hand's Binding: batch deforms from these, not from the object."""
    import handsculpt.blender as hsb  # noqa: PLC0415

    which = {} if hand is None else {"hand": hand}
    if settings.method != "earlier":     # the earlier method has no projection centre
        hsb.place_center(anchor, grid5_mm, settings, palm_sign=palm_sign, **which)
    if hand is not None:
        which["rule"] = rule
    return hsb.bind_object(obj, anchor, grid5_mm, settings, palm_sign=palm_sign, **which)


class HandFrames:
    """Deforms the job's rest mesh by its hands, frame after frame: each hand's surface refitted
    (in local space, with its bind's parameters) to its grid of the frame, its projection the
    bind-time one, and the bindings combined by TwoHandBinding (one hand: exactly hs.deform)."""

    def __init__(self, bindings: dict, rest: np.ndarray, matrix: np.ndarray, bind_grids: dict,
                 border_mm: float, rule: str = "distance"):
        import handsculpt as hs  # noqa: PLC0415
        from ..blender._common import transform_points  # noqa: PLC0415

        self._hs, self._transform = hs, transform_points
        self.rest, self.matrix, self.border = rest, matrix, border_mm
        self.both = TwoHandBinding(bindings, rule)
        self.hands = self.both.hands
        self.surfaces, self.projections = {}, {}
        for h in self.hands:
            binding = bindings[h]
            self.projections[h] = binding.projection      # the bind-time projection
            grid7 = transform_points(matrix, hs.extend_grid(bind_grids[h], border_mm))
            self.surfaces[h] = hs.HandSurface(grid7, np.asarray(binding.params_u),
                                              np.asarray(binding.params_v))

    def mapped(self) -> dict[str, int]:
        """Vertices each hand maps, and with two hands "both": those either maps."""
        counts = {h: int(b.mapped_count) for h, b in self.both.bindings.items()}
        if len(self.hands) == 2:
            left, right = (np.asarray(self.both.bindings[h].mapped) for h in HANDS)
            counts["both"] = int(np.count_nonzero(left | right))
        return counts

    def deform(self, grids: dict, j: int, out: np.ndarray) -> np.ndarray:
        """Frame j of the chunk's grids ({hand: (m, 5, 5, 3) mm}) into out."""
        for h in self.hands:
            self.surfaces[h].refit(self._transform(
                self.matrix, self._hs.extend_grid(grids[h][j], self.border)))
        return self.both.deform(self.rest, self.surfaces, self.projections, out=out)
