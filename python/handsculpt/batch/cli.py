"""The `handsculpt batch` command line: its options, turned into settings, jobs and a run."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

from .argtypes import check_address, gigabytes, number, positive_int, scheduler_address
from .cluster import SCHEDULER_ENV
from .dispatch import run_batch
from .hands import RULES
from .manifest import OutputExists
from .mesh import AXES, AXIS_FORMATS, BatchError, UsageError, check_axes
from .settings import (FORMATS, MAX_FRAMES, MAX_GB, MIN_CENTER_DISTANCE_MM, BatchSettings,
                       PlanLimits, make_jobs)

__all__ = ["DESCRIPTION", "INTERRUPTED_EXIT", "add_arguments", "main", "run_from_args"]

DESCRIPTION = "Batch deformation: recorded glove logs -> point caches of a mesh, with no one at " \
    "a screen."

# Ctrl-C (SIGINT): the shell's status for a command ended by SIGINT (128 + 2), and its line.
INTERRUPTED_EXIT = 130
INTERRUPTED = ("handsculpt batch: interrupted (Ctrl-C); the finished jobs and the frames on "
               "disk are kept: the same command with --resume goes on from them")


def _anchor(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(x) for x in text.replace(" ", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected tx,ty,tz,scale, got {text!r}") from None
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f"expected 4 numbers tx,ty,tz,scale, got {text!r}")
    return values  # type: ignore[return-value]


# BatchSettings fields -> the options that set them, for argparse-style errors.
_OPTIONS = {"fps": "--fps", "start": "--start", "end": "--end", "bind_time": "--bind-time",
            "mode": "--mode", "center_distance_mm": "--dc", "border_mm": "--border",
            "ramp": "--ramp", "parameterization": "--parameterization", "anchor": "--anchor",
            "object_name": "--object", "format": "--format", "method": "--method",
            "alpha": "--alpha", "up_axis": "--up-axis", "forward_axis": "--forward-axis",
            "blend_rule": "--blend-rule"}


def _axis(text: str) -> str:
    """An axis (argparse type): X Y Z -X -Y -Z, or Blender's NEGATIVE_X ... (any case)."""
    name = text.strip().upper().replace("NEGATIVE_", "-")
    if name not in AXES:
        raise argparse.ArgumentTypeError(f"expected one of {' '.join(AXES)}, got {text!r}")
    return name


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds `handsculpt batch`'s arguments to `parser` (the command line's subcommand shares
    them)."""
    parser.add_argument("logs", nargs="+", metavar="LOG", help="glove logs (HSLOG, .gz too); a "
                        "two-hand log deforms with both hands")
    parser.add_argument("--pair", action="store_true", help="join a left and a right log named "
                        "STEM.left.hslog and STEM.right.hslog (any log suffix) into one two-hand "
                        "job named STEM; other logs stay jobs of their own")
    parser.add_argument("--blend-rule", choices=RULES, default="distance",
                        help="two hands: how their displacements combine where both map a "
                        "vertex: distance (the nearer palm leads: a squeeze; default), border "
                        "(an average), sum (added)")
    parser.add_argument("--mesh", required=True, help=".blend, OBJ, PLY, STL, glTF/GLB, USD, "
                        "Alembic")
    parser.add_argument("--object", help="the mesh object's name (needed when the file has "
                        "several)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--format", nargs="+", default=["pc2"], choices=FORMATS,
                        help="outputs (default pc2; blend, abc and usd add the pc2 they play)")
    parser.add_argument("--start", type=number, help="first frame's log time, s (default: the "
                        "first sample)")
    parser.add_argument("--end", type=number, help="last frame's log time, s (default: the last "
                        "sample)")
    parser.add_argument("--bind-time", type=number, help="log time of the bind pose, s "
                        "(default: --start)")
    parser.add_argument("--fps", type=number, default=30.0, help="frame rate (default 30)")
    parser.add_argument("--method", choices=("ray", "earlier"), default="ray",
                        help="ray: the paper's method (default); earlier: its earlier method "
                             "(paper §2; --mode and --dc do not apply)")
    parser.add_argument("--alpha", type=number, default=0.5, help="earlier method: blend of the "
                        "surface normal (0) and the base plane's normal (1) (default 0.5)")
    parser.add_argument("--mode", choices=("central", "parallel"), default="central")
    parser.add_argument("--dc", type=number, default=250.0, help="d_c in mm, + in front of "
                        f"the palm, - behind the hand, at least {MIN_CENTER_DISTANCE_MM:g} in "
                        "size (default 250)")
    parser.add_argument("--border", type=number, default=20.0, help="border ring, mm (default 20)")
    parser.add_argument("--ramp", choices=("linear", "smooth", "none"), default="linear")
    parser.add_argument("--no-refine", action="store_true", help="the paper's hit (no Newton)")
    parser.add_argument("--parameterization", choices=("chord", "uniform"), default="chord")
    parser.add_argument("--anchor", type=_anchor, help='"tx,ty,tz,scale": the anchor Empty '
                        "(hand mm -> scene); default: the .blend's HandSculpt anchor, else the "
                        "origin at 0.001 per mm")
    parser.add_argument("--jobs", type=positive_int, default=1,
                        help="local worker processes (default 1: this process); the same "
                        "outputs for any number")
    parser.add_argument("--chunk-frames", type=positive_int, metavar="N",
                        help="cut each job into chunks of N frames that run in parallel "
                        "(default: whole logs locally, 2048 frames on a cluster); the same "
                        "outputs for any N")
    parser.add_argument("--scheduler", metavar="ADDRESS", type=scheduler_address,
                        help=f"run on the Dask cluster of this scheduler (tcp://HOST:PORT; "
                        f"default: the {SCHEDULER_ENV} environment variable, else this "
                        "machine): its workers run `handsculpt worker` (or `dask worker "
                        "--preload handsculpt.batch.worker`) and see the logs, meshes and "
                        "--out at the same paths")
    parser.add_argument("--max-frames", type=positive_int, default=MAX_FRAMES,
                        help=f"refuse a job planning more frames (default {MAX_FRAMES:,}: "
                        "9 hours at 30 fps; a stray timestamp plans millions)")
    parser.add_argument("--max-gb", type=gigabytes, default=MAX_GB,
                        help=f"refuse a job whose outputs would pass this many GB (default "
                        f"{MAX_GB:g})")
    formats = "/".join(AXIS_FORMATS.values())
    parser.add_argument("--up-axis", type=_axis, metavar="AXIS",
                        help=f"{formats} meshes: the file's up axis, X Y Z -X -Y -Z (default: "
                        "the importer's: Y for OBJ, Z for PLY/STL); write a negative one as "
                        "--up-axis=-Y. Other meshes (glTF, USD, Alembic, .blend) take no axes "
                        "and give an error")
    parser.add_argument("--forward-axis", type=_axis, metavar="AXIS",
                        help=f"{formats} meshes: the file's forward axis (default: the "
                        "importer's: -Z for OBJ, Y for PLY/STL). A mesh written Z-up as OBJ: "
                        "--up-axis Z --forward-axis Y")
    parser.add_argument("--strict", action="store_true",
                        help="fail a job whose result is empty: under 1%% of the vertices "
                        "mapped, or a largest displacement of 0 (default: a warning)")
    parser.add_argument("--resume", action="store_true", help="keep finished jobs (their outputs "
                        "checked against their manifest NAME.json) and frames")
    parser.add_argument("--overwrite", action="store_true", help="replace existing files of the "
                        "outputs' names (default: refused, exit 2)")
    parser.add_argument("--quiet", action="store_true", help="errors and warnings only")
    parser.set_defaults(_batch_parser=parser)    # run_from_args' errors name the option


def _usage_error(args: argparse.Namespace, message: str) -> int:
    """An argparse-style error (usage, then 'error: argument --X: ...'), exit status 2."""
    parser = getattr(args, "_batch_parser", None)
    if parser is not None:
        parser.error(message)                # exits 2
    print(f"handsculpt batch: error: {message}", file=sys.stderr)
    return 2


def run_from_args(args: argparse.Namespace) -> int:
    """Runs the batch the parsed arguments describe; returns the exit status."""
    try:
        settings = BatchSettings(
            fps=args.fps, start=args.start, end=args.end, bind_time=args.bind_time,
            mode=args.mode, center_distance_mm=args.dc, border_mm=args.border, ramp=args.ramp,
            refine=not args.no_refine, parameterization=args.parameterization,
            anchor=args.anchor, object_name=args.object, formats=tuple(args.format),
            method=args.method, alpha=args.alpha, up_axis=getattr(args, "up_axis", None),
            forward_axis=getattr(args, "forward_axis", None),
            blend_rule=getattr(args, "blend_rule", "distance"))
        check_axes(args.mesh, settings.up_axis, settings.forward_axis)
    except ValueError as exc:
        field, _, problem = str(exc).partition(": ")
        option = _OPTIONS.get(field)
        return _usage_error(args, f"argument {option}: {problem}" if option else str(exc))
    if args.jobs < 1:
        return _usage_error(args, "argument --jobs: expected a positive integer")
    # Past 1e12 GB (a zettabyte) a limit is no limit; the cap keeps the int finite.
    limits = PlanLimits(max_frames=args.max_frames,
                        max_bytes=max(int(min(args.max_gb, 1e12) * 1e9), 1))
    try:
        jobs = make_jobs(args.logs, args.mesh, args.out, settings, limits,
                         strict=getattr(args, "strict", False), pair=getattr(args, "pair", False))
    except ValueError as exc:                # --pair: a log without its other hand
        return _usage_error(args, f"argument --pair: {exc}")
    scheduler = getattr(args, "scheduler", None) or os.environ.get(SCHEDULER_ENV) or None
    if scheduler and not getattr(args, "scheduler", None):
        try:
            scheduler = check_address(scheduler)
        except ValueError as exc:
            return _usage_error(args, f"{SCHEDULER_ENV}={scheduler}: {exc}")
    try:
        results = run_batch(jobs, n_jobs=args.jobs, resume=args.resume, quiet=args.quiet,
                            chunk_frames=getattr(args, "chunk_frames", None),
                            scheduler=scheduler, overwrite=getattr(args, "overwrite", False))
    except OutputExists as exc:              # a usage error: said before any work
        print(f"handsculpt batch: error: {exc}", file=sys.stderr)
        return 2
    except UsageError as exc:                # --bind-time / --pair, shown wrong by the logs
        return _usage_error(args, str(exc))
    except BatchError as exc:                # the output folder is another run's
        print(f"handsculpt batch: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:                # Ctrl-C: a line, not a traceback
        print(INTERRUPTED, file=sys.stderr)
        return INTERRUPTED_EXIT
    failed = [r for r in results if not r.ok]
    if failed:
        print(f"handsculpt batch: {len(failed)} of {len(results)} jobs failed", file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """`handsculpt batch` from `argv` (default: sys.argv); returns the exit status."""
    parser = argparse.ArgumentParser(prog="handsculpt batch", description=DESCRIPTION)
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))
