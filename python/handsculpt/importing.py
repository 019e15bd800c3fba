"""Imports recordings made by other tools as HandSculpt logs, one per hand and take.

`handsculpt import FORMAT FILE... --out DIR` writes HSLOG files (gzip) and prints what it wrote.

Every format has an importer in `handsculpt.logs.importers` that reads one file into logs in
memory (`import_FORMAT(path, *, hand=None, split=True, **options) -> list[GloveLog]`), named in
that package's registry (`FORMATS`); this module only chooses the importer, names the files and
writes them. Names: the input's stem, then
``.left``/``.right`` (or ``.station2``) when one file holds several hands (stations), then
``.takeK`` when its clock restarts (`logs.takes.take_name`), then ``.hslog.gz``.

With ``--both`` the hands become one two-hand log (HSLOG version 3) per take instead of a log per
hand: the left and the right log of each take, from one file that holds both hands (Leap,
MediaPipe, WebXR frames of both hands) or from several files of one hand each (the shared WebXR
poses, poses-left.json and poses-right.json), are paired (`pair_hands`). A two-hand log is named
after its input's stem, or the part the inputs' stems begin with (``poses-left`` and
``poses-right``: ``poses``), then ``.takeK``; a take that only one hand has stays a one-hand log
named as without ``--both`` but always with its hand; tracker logs are never paired. Two logs of
one hand in one take are refused, naming both files.

Nothing is written for a file that fails to import, and nothing is overwritten unless
``--overwrite`` is given; two inputs that would write the same name are refused before anything
is written.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .logs.importers import FORMATS, importer

__all__ = ["ImportedHands", "ImportedLog", "add_arguments", "import_file", "output_names",
           "pair_hands", "run_from_args"]

# Suffixes dropped from an input's name to make the stem of its logs.
_INPUT_SUFFIXES = (".gz", ".lz", ".json", ".csv", ".txt", ".raw", ".bin", ".dat", ".hslog")


@dataclasses.dataclass
class ImportedLog:
    """One log an import produced, and the name it is written under."""

    log: Any          # GloveLog
    name: str


@dataclasses.dataclass
class ImportedHands:
    """One two-hand log an import with --both produced, the name it is written under, and the
    files its hands came from."""

    logs: dict        # {hand: GloveLog}, left first
    name: str
    sources: tuple = ()


def _stem(path: str | os.PathLike) -> str:
    name = Path(path).name
    while True:
        for suffix in _INPUT_SUFFIXES:
            if name.lower().endswith(suffix) and len(name) > len(suffix):
                name = name[: -len(suffix)]
                break
        else:
            return name


def _part(log: Any) -> str:
    """What tells one hand (or tracker station) of a file from another: 'left', 'right',
    'station2', or '' when the log says neither."""
    from .logs.format import declared_hand

    if "station" in log.header and log.kind == "tracker":
        return f"station{log.header['station']}"
    return declared_hand(log.header) or ""


def output_names(path: str | os.PathLike, logs: Sequence[Any]) -> list[str]:
    """The file name of each of one input's logs (see the module docstring)."""
    from .logs.takes import take_name

    stem = _stem(path)
    parts = [_part(log) for log in logs]
    several = len(set(parts)) > 1
    names = []
    for log, part in zip(logs, parts):
        base = f"{stem}.{part}" if several and part else stem
        take, takes = int(log.header.get("take", 1)), int(log.header.get("takes", 1))
        names.append(take_name(base, take, takes))
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: its logs would share file names {names}")
    return names


def _common_stem(paths: Sequence[str]) -> str:
    """The stem of one input; of several, the part their stems begin with (``poses-left``,
    ``poses-right``: ``poses``), without a trailing '-', '_' or '.'; where they share none, the
    stems joined by '+'."""
    stems = list(dict.fromkeys(_stem(path) for path in paths))
    common = os.path.commonprefix(stems).rstrip("-_. ")
    return common or "+".join(stems)


def pair_hands(imported: Sequence[tuple[str, Sequence[ImportedLog]]]
               ) -> list[ImportedLog | ImportedHands]:
    """--both: the logs of one or several inputs [(path, its logs)] as two-hand logs, one per
    take where both hands have it (see the module docstring); the rest as they were, a one-hand
    log's name with its hand. ValueError naming both files where one take has two logs of one
    hand."""
    from .logs.takes import take_name

    takes: dict[int, dict[str, tuple[str, Any]]] = {}
    most: dict[int, int] = {}
    out: list[ImportedLog | ImportedHands] = []
    for path, items in imported:
        for item in items:
            log = item.log
            if log.kind == "tracker":
                out.append(item)
                continue
            take = int(log.header.get("take", 1))
            hands = takes.setdefault(take, {})
            if log.hand in hands:
                first = hands[log.hand][0]
                where = f"{path} holds two" if first == path else f"{first} and {path} both hold a"
                raise ValueError(f"--both: {where} {log.hand} hand{'s' if first == path else ''} "
                                 f"for take {take}")
            hands[log.hand] = (path, log)
            most[take] = max(most.get(take, 1), int(log.header.get("takes", 1)))
    count = max(most.values(), default=1)
    for take, hands in sorted(takes.items()):
        paths = [path for path, _ in hands.values()]
        if len(hands) == 2:
            name = take_name(_common_stem(paths), take, count)
            out.append(ImportedHands({hand: hands[hand][1] for hand in ("left", "right")},
                                     name, tuple(dict.fromkeys(paths))))
        else:
            (hand, (path, log)), = hands.items()
            out.append(ImportedLog(log, take_name(f"{_stem(path)}.{hand}", take, count)))
    return out


def import_file(fmt: str, path: str | os.PathLike, **options) -> list[ImportedLog]:
    """Imports one file: its logs and their file names. Importer errors (LogFormatError,
    ValueError, OSError) pass through; every importer refuses a FIFO, device or folder before
    reading it (LogFormatError: reading one would block or never end)."""
    logs = importer(fmt)(path, **options)
    if not logs:
        raise ValueError(f"{path}: no samples to import")
    return [ImportedLog(log, name) for log, name in zip(logs, output_names(path, logs))]


# Command-line flag -> the importer keyword it sets (only flags given are passed).
_FLAGS = {"hand": "hand", "map": "map", "units": "units", "rate": "rate_hz", "times": "times",
          "coordinates": "coordinates", "image_size": "image_size", "mirrored": "mirrored",
          "items": "items", "binary": "binary"}


# The --units each format takes, where it takes fewer than the flag's choices.
_UNITS_OF = {"webxr": ("mm", "m"), "openxr": ("mm", "m"), "fastrak": ("cm", "in")}


def _options(args: argparse.Namespace) -> dict[str, Any]:
    """The importer keyword arguments the command line gave: only those given, so each importer
    sees just the options it takes; a flag its format does not take is refused by name."""
    import inspect

    options: dict[str, Any] = {"split": not args.no_split}
    for flag, keyword in _FLAGS.items():
        value = getattr(args, flag, None)
        if value is not None:
            options[keyword] = value
    units = _UNITS_OF.get(args.format)
    if units and options.get("units", units[0]) not in units:
        raise ValueError(f"--units {options['units']} does not apply to format {args.format} "
                         f"(expected {' or '.join(units)})")
    accepted = inspect.signature(importer(args.format)).parameters
    flags = {keyword: flag for flag, keyword in _FLAGS.items()}
    for keyword in options:
        if keyword not in accepted:
            name = "--no-split" if keyword == "split" else "--" + flags[keyword].replace("_", "-")
            raise ValueError(f"{name} does not apply to format {args.format}")
    return options


def _image_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive size, got {text!r}")
    return w, h


def _items(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected item numbers like 2,11,1, got {text!r}") \
            from None


def _rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < 1e6:
        raise argparse.ArgumentTypeError(f"expected a rate in Hz above 0, got {text!r}")
    return value


def _describe(log: Any) -> str:
    from .logs.format import declared_hand

    if isinstance(log, dict):
        return "two hands: " + "; ".join(f"{hand}: {_describe(one)}" for hand, one in log.items())
    n = len(log)
    span = float(log.times[-1] - log.times[0]) if n else 0.0
    bits = [f"{n} samples", f"{span:.3f} s", log.kind]
    hand = declared_hand(log.header)
    if hand and log.kind != "tracker":
        bits.append(f"{hand} hand ({log.header.get('handedness_source', 'default')})")
    if log.header.get("takes", 1) > 1:
        bits.append(f"take {log.header['take']} of {log.header['takes']}")
    warnings_ = log.header.get("range_warnings") or []
    if warnings_:
        bits.append(f"{len(warnings_)} joint(s) out of range")
    return ", ".join(bits)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("format", choices=list(FORMATS), metavar="FORMAT",
                        help="; ".join(f"{k}: {v[2]}" for k, v in FORMATS.items()))
    parser.add_argument("files", nargs="+", metavar="FILE", help="recordings to import")
    parser.add_argument("--out", required=True, help="output folder (made if missing)")
    parser.add_argument("--map", help="csv/angles: the JSON map naming the columns (required)")
    parser.add_argument("--hand", choices=("left", "right"),
                        help="declare the hand (default: from the data); a declared hand that "
                             "the joints' chirality contradicts is warned about")
    parser.add_argument("--no-split", action="store_true",
                        help="refuse a clock that restarts instead of splitting it into takes")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace existing logs (each is replaced whole, atomically: a "
                             "failed write keeps the old one; a symlink is replaced by the new "
                             "file, the file it pointed to is left as it was)")
    parser.add_argument("--strict", action="store_true",
                        help="refuse (exit 1, nothing written for it) a file that import "
                             "warns about as implausible instead of warning: a hand size outside "
                             "the adult range (a units mistake), or a clock that stands still or "
                             "runs backwards")
    parser.add_argument("--both", action="store_true",
                        help="write one two-hand log per take (HSLOG version 3) from the left and "
                             "right hands of the files, instead of one log per hand")
    group = parser.add_argument_group("format options")
    group.add_argument("--units", choices=("mm", "cm", "m", "in"),
                       help="webxr/openxr: the joints' units, mm or m (default mm); "
                            "fastrak: the capture's units (default cm)")
    group.add_argument("--rate", type=_rate, help="Hz: webxr/openxr with --times index, "
                       "mediapipe without times, fastrak (default: its update rate)")
    group.add_argument("--times", choices=("auto", "recorded", "index"),
                       help="webxr/openxr: the frames' recorded times, or one per 1/RATE s "
                            "(default auto: recorded, unless the frames are snapshots taken over "
                            "a second apart, which become one pose a second)")
    group.add_argument("--coordinates", choices=("world", "image"),
                       help="mediapipe: which landmarks (default: world where the file has them)")
    group.add_argument("--image-size", type=_image_size, metavar="WxH",
                       help="mediapipe image landmarks: the image size in pixels")
    group.add_argument("--not-mirrored", dest="mirrored", action="store_false", default=None,
                       help="mediapipe: the images are not mirrored (a photo or a rear camera; "
                            "the labels assume a mirrored selfie view)")
    group.add_argument("--items", type=_items, help="fastrak: the output list, e.g. 2,11,1 "
                       "(default: detected from the records)")
    group.add_argument("--binary", action="store_true", default=None,
                       help="fastrak: binary records (default: detected)")
    group.add_argument("--ascii", dest="binary", action="store_false",
                       help="fastrak: ASCII records (default: detected)")


def _check_out(out: Path) -> str | None:
    """What is wrong with --out as a folder to write into (a file, or below one), or None."""
    for folder in (out, *out.parents):
        if folder.exists() or folder.is_symlink():
            if folder.is_dir():
                return None
            what = "is a file, not a folder" if folder == out else f"is below {folder}, a file"
            return f"--out {out}: {what}"
    return None


def _write(item: ImportedLog | ImportedHands, target: Path) -> None:
    """Writes one output atomically (logs.write_log / write_hands, through handsculpt.atomic);
    the old file at target, if any, is replaced only by a whole new one."""
    from .logs import write_hands, write_log

    if isinstance(item, ImportedHands):
        write_hands(item.logs, target, overwrite=True)
    else:
        write_log(item.log, target, overwrite=True)


def _print_warning(path: str, message: str) -> None:
    text = str(message)
    print(f"warning: {text if text.startswith(path) else f'{path}: {text}'}", file=sys.stderr)


def run_from_args(args: argparse.Namespace) -> int:
    """Imports every file; returns 0 when all imported, 1 when any failed (the others are
    still written), 2 for a usage error (an option, --out that is a file)."""
    from .atomic import WriteError, describe
    from .logs import LogFormatError
    from .plausibility import check_import

    out = Path(args.out)
    try:
        options = _options(args)
    except ValueError as exc:
        print(f"handsculpt import: {exc}", file=sys.stderr)
        return 2
    problem = _check_out(out)
    if problem:
        print(f"handsculpt import: {problem}", file=sys.stderr)
        return 2
    planned: dict[Path, str] = {}
    results: list[tuple[str, list[ImportedLog]]] = []
    failed = 0
    for path in args.files:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                imported = import_file(args.format, path, **options)
                check_import(path, [item.log for item in imported], strict=args.strict)
            except (LogFormatError, ValueError, OSError, TypeError) as exc:
                print(f"handsculpt import: {exc}", file=sys.stderr)
                failed += 1
                continue
        for w in caught:
            _print_warning(str(path), w.message)
        results.append((str(path), imported))
    outputs = [(path, item) for path, items in results for item in items]
    if args.both:
        try:
            outputs = [(" and ".join(getattr(item, "sources", ())) or "", item)
                       for item in pair_hands(results)]
        except ValueError as exc:
            print(f"handsculpt import: {exc}", file=sys.stderr)
            return 1
    for path, item in outputs:
        target = out / item.name
        if target in planned:
            print(f"handsculpt import: {path or 'an input'} and {planned[target]} would both "
                  f"write {target}", file=sys.stderr)
            return 1
        planned[target] = str(path)
    if results:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f"handsculpt import: cannot make the folder {out}: {describe(exc)}",
                  file=sys.stderr)
            return 1
    if not args.overwrite:
        existing = [str(t) for t in planned if os.path.lexists(t)]
        if existing:
            print(f"handsculpt import: would overwrite {', '.join(existing)} "
                  "(give --overwrite)", file=sys.stderr)
            return 1
    for _, item in outputs:
        target = out / item.name
        try:
            _write(item, target)
        except OSError as exc:      # WriteError: "cannot write TARGET: REASON", the old file kept
            error = exc if isinstance(exc, WriteError) else WriteError(target, describe(exc))
            print(f"handsculpt import: {error}", file=sys.stderr)
            failed += 1
            continue
        print(f"wrote {target}: {_describe(getattr(item, 'logs', None) or item.log)}")
    return 1 if failed else 0
