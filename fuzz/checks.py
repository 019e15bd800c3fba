"""What the fuzz targets check on every result: the contract of a GloveLog (finite values, times
that never decrease, arrays of the shapes the header says, poses that can be normalised), and the
plumbing every target shares (a scratch folder for the input file, the warnings policy).

A violation raises `InvariantError`: the code under test returned without complaint, but what it
returned breaks its contract.
"""

from __future__ import annotations

import atexit
import dataclasses
import functools
import shutil
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from handsculpt import logs
from handsculpt.hand import SENSOR_NAMES

# Relative slack on a quaternion's length after the decoder normalised it (float64 rounding).
UNIT_TOLERANCE = 1e-9
# The shortest quaternion the readers accept (the log format's floor): shorter cannot be normalised.
MIN_QUATERNION_NORM = 1e-9


class InvariantError(AssertionError):
    """A result the code under test returned without complaint, but that breaks its contract."""


@dataclasses.dataclass(frozen=True)
class Target:
    name: str
    run: Callable[[bytes], None]
    max_len: int  # the largest input the fuzzer makes (bytes), to keep the corpus small


_scratch_dir: Path | None = None


def scratch(name: str) -> Path:
    """A path in a private scratch folder (on /dev/shm where there is one), removed at exit."""
    global _scratch_dir
    if _scratch_dir is None:
        shm = Path("/dev/shm")
        _scratch_dir = Path(tempfile.mkdtemp(prefix="handsculpt-fuzz-",
                                             dir=shm if shm.is_dir() else None))
        atexit.register(shutil.rmtree, _scratch_dir, ignore_errors=True)
    return _scratch_dir / name


def warnings_policy(target: Callable[[bytes], None]) -> Callable[[bytes], None]:
    """The target with numpy's RuntimeWarning raised as an error and the readers' LogWarning
    ignored."""
    @functools.wraps(target)
    def run(data: bytes) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            warnings.simplefilter("ignore", logs.LogWarning)
            target(data)
    return run


def check(condition: bool, message: str) -> None:
    if not condition:
        raise InvariantError(message)


def _norms(q: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is what is being checked
        return np.linalg.norm(q, axis=-1)


def check_unit(q: np.ndarray, what: str) -> None:
    check(q.shape[-1] == 4 and bool(np.all(np.isfinite(q))), f"{what}: not a finite quaternion: "
           f"{q!r}")
    norms = _norms(q)
    check(bool(np.all(np.abs(norms - 1.0) <= UNIT_TOLERANCE)),
           f"{what}: quaternion of length {norms!r}, expected 1")


def check_times(times: np.ndarray, what: str) -> None:
    check(times.dtype == np.float64 and times.ndim == 1, f"{what}: times {times.dtype} "
           f"{times.shape}")
    check(bool(np.all(np.isfinite(times))), f"{what}: non-finite times")
    check(bool(np.all(np.diff(times) >= 0)), f"{what}: times decrease")


def _check_poses(log: logs.GloveLog, what: str, unit: bool) -> None:
    n = len(log)
    check(log.has_pose.shape == (n,), f"{what}: has_pose of shape {log.has_pose.shape}")
    if not log.has_pose.any():
        check(log.position is None and log.orientation is None, f"{what}: poses without has_pose")
        return
    check(log.position.shape == (n, 3) and log.orientation.shape == (n, 4),
           f"{what}: pose arrays of shapes {log.position.shape}, {log.orientation.shape}")
    check(bool(np.all(np.isfinite(log.position[log.has_pose]))), f"{what}: non-finite position")
    q = log.orientation[log.has_pose]
    if unit:
        check_unit(q, f"{what}: orientation")
        return
    # A log keeps its quaternions as written; whoever uses one normalises it (rotations.normalize),
    # so its length must be finite and not zero in float64.
    norms = _norms(q)
    check(bool(np.all(np.isfinite(norms) & (norms >= MIN_QUATERNION_NORM))),
           f"{what}: orientation of length {norms!r} cannot be normalised")


def check_log(log: logs.GloveLog, what: str, unit: bool = False) -> None:
    """The contract of a GloveLog that read_log or import_csv (unit=True: quaternions already
    normalised) returned."""
    check_times(log.times, what)
    n = len(log)
    if log.kind == "glove":
        check(log.raw is not None and log.raw.dtype == np.uint8
               and log.raw.shape == (n, log.sensors), f"{what}: raw sensor array {log.raw!r}")
    elif log.kind == "angles":
        check_angles(log, what)
    elif log.kind == "tracker":
        check(log.raw is None and log.joints is None and log.angles is None
              and bool(log.has_pose.all()), f"{what}: a tracker log with samples without a pose")
    else:
        check(log.joints is not None and log.joints.shape == (n, log.header["joints"], 3),
               f"{what}: joints array of shape {getattr(log.joints, 'shape', None)}")
        check(bool(np.all(np.isfinite(log.joints))), f"{what}: non-finite joints")
    check(log.skipped == len(log.skipped_lines), f"{what}: skipped {log.skipped} lines but "
           f"lists {len(log.skipped_lines)}")
    _check_poses(log, what, unit)


def check_angles(log: logs.GloveLog, what: str) -> None:
    """An angles log: (n, 22) finite degrees within the log limit, sensors given by name."""
    n = len(log)
    check(log.raw is None and log.joints is None, f"{what}: an angles log with raw or joints")
    check(log.angles is not None and log.angles.dtype == np.float64
          and log.angles.shape == (n, len(SENSOR_NAMES)),
          f"{what}: angles array of shape {getattr(log.angles, 'shape', None)}")
    check(bool(np.all(np.abs(log.angles) <= logs.MAX_ANGLE)),
          f"{what}: angles not finite or beyond ±{logs.MAX_ANGLE:g}")
    given = log.header.get("sensors_given", [])
    check(isinstance(given, list) and set(given) <= set(SENSOR_NAMES),
          f"{what}: sensors_given {given!r}")
