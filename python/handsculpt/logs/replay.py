"""Replaying logs: Replay plays a GloveLog back by time (interpolated frames, hand grids) or by
recorded sample.

Between two samples, each kind of log is interpolated in what it measures: glove logs linearly in
their raw sensor values (so linearly in the calibrated angles), angle logs linearly in the angles,
joints logs down their bone chains (`bones`: the wrist linear, each bone's direction by slerp and
its length linearly, so no finger shrinks while it bends), and the wrist pose of any log by
position (linear) and orientation (slerp)."""

from __future__ import annotations

import dataclasses
import math
import os
import time
from typing import Any, Iterator

import numpy as np

from ..rotations import IDENTITY, slerp
from .bones import interpolate_joints
from .format import GloveLog, LogFormatError
from .reader import read_log

# Frames interpolated together by Replay.frames.
FRAME_CHUNK = 1024


@dataclasses.dataclass(frozen=True)
class ReplayFrame:
    """One replayed instant. From `Replay.at` the values are interpolated (raw is float64); from
    `Replay.sample` they are the recorded ones (raw is uint8). None where the log has no such data
    (or, for the pose, no pose near that time): raw for glove logs, angles for angle logs, joints
    for joints logs, only the pose for tracker logs."""

    time: float
    index: int                          # the recorded sample at or before `time`
    raw: np.ndarray | None              # (sensors,)
    position: np.ndarray | None         # (3,)
    orientation: np.ndarray | None      # (4,) (w, x, y, z)
    joints: np.ndarray | None           # (k, 3)
    angles: np.ndarray | None = None    # (22,) degrees, hand.SENSOR_NAMES order


class Replay:
    """Plays a GloveLog back: by time (`at`, `frames`, `play`) or by sample (`sample`, iteration).

    Interpolation between the samples around t: sensors, angles and positions linearly, joints
    down their bone chains (lengths kept, see `bones`), orientation by slerp; times before the
    first sample or after the last are clamped to it. When only one of the two samples has a
    pose, its pose is held; when neither has, there is none.
    A cursor (`seek`, `time`) is where iteration and `play` start.
    """

    def __init__(self, log: GloveLog | str | os.PathLike):
        self.log = log if isinstance(log, GloveLog) else read_log(log)
        if len(self.log) == 0:
            raise ValueError(f"{self.log.path or 'log'}: no samples to replay")
        self.times = self.log.times
        self._cursor = float(self.times[0])

    def __len__(self) -> int:
        return len(self.times)

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def time(self) -> float:
        """The cursor."""
        return self._cursor

    def seek(self, t: float) -> int:
        """Moves the cursor to t (clamped to the log); returns the sample index at or before it."""
        if not math.isfinite(t):
            raise ValueError(f"t: expected finite seconds, got {t}")
        self._cursor = min(max(float(t), self.start), self.end)
        return self.index_at(self._cursor)

    def index_at(self, t: float) -> int:
        """The index of the last sample at or before t (0 before the start)."""
        return max(int(np.searchsorted(self.times, t, side="right")) - 1, 0)

    def sample(self, i: int) -> ReplayFrame:
        """Sample i exactly as recorded (negative i counts from the end)."""
        n = len(self.times)
        if not -n <= i < n:
            raise IndexError(f"sample index {i} out of range for {n} samples")
        i %= n
        log = self.log
        pose = bool(log.has_pose[i])
        return ReplayFrame(
            time=float(self.times[i]), index=i,
            raw=None if log.raw is None else log.raw[i].copy(),
            position=log.position[i].copy() if pose else None,
            orientation=log.orientation[i].copy() if pose else None,
            joints=None if log.joints is None else log.joints[i].copy(),
            angles=None if log.angles is None else log.angles[i].copy())

    def _interpolate(self, ts: np.ndarray) -> dict[str, np.ndarray | None]:
        """Interpolated arrays for the times ts (m,): time, index, raw, angles, position,
        orientation, joints (NaN pose rows where there is no pose)."""
        times, log = self.times, self.log
        n = len(times)
        ts = np.asarray(ts, dtype=np.float64)
        if not np.isfinite(ts).all():
            raise ValueError(f"times: expected finite seconds, got {ts[~np.isfinite(ts)][:3]}")
        ts = np.clip(ts, times[0], times[-1])
        i0 = np.clip(np.searchsorted(times, ts, side="right") - 1, 0, n - 1)
        i1 = np.minimum(i0 + 1, n - 1)
        span = times[i1] - times[i0]
        u = np.where(span > 0, (ts - times[i0]) / np.where(span > 0, span, 1.0), 0.0)

        def lerp(values: np.ndarray) -> np.ndarray:
            a = values[i0].astype(np.float64)
            b = values[i1].astype(np.float64)
            shape = (-1,) + (1,) * (a.ndim - 1)
            return a + (b - a) * u.reshape(shape)

        out: dict[str, Any] = {"time": ts, "index": i0, "raw": None, "angles": None,
                               "joints": None, "position": None, "orientation": None}
        if log.raw is not None:
            out["raw"] = lerp(log.raw)
        if log.angles is not None:
            out["angles"] = lerp(log.angles)
        if log.joints is not None:
            out["joints"] = interpolate_joints(log.joints[i0], log.joints[i1], u, log.layout)
        if log.position is not None:
            has0, has1 = log.has_pose[i0], log.has_pose[i1]
            position = lerp(np.nan_to_num(log.position))
            # Rows where neither sample has a pose slerp identities; they become NaN below.
            known = np.where(log.has_pose[:, None], log.orientation, IDENTITY)
            orientation = slerp(np.where(has0[:, None], known[i0], known[i1]),
                                np.where(has1[:, None], known[i1], known[i0]), u)
            # Hold the one pose there is; none when neither sample has one.
            only0, only1 = has0 & ~has1, has1 & ~has0
            position[only0] = log.position[i0[only0]]
            position[only1] = log.position[i1[only1]]
            orientation[only0] = log.orientation[i0[only0]]
            orientation[only1] = log.orientation[i1[only1]]
            neither = ~has0 & ~has1
            position[neither] = np.nan
            orientation[neither] = np.nan
            out["position"], out["orientation"] = position, orientation
        return out

    @staticmethod
    def _frame(arrays: dict[str, Any], j: int) -> ReplayFrame:
        def row(name: str) -> np.ndarray | None:
            values = arrays[name]
            if values is None or np.isnan(values[j]).any():
                return None
            return values[j]

        return ReplayFrame(time=float(arrays["time"][j]), index=int(arrays["index"][j]),
                           raw=row("raw"), position=row("position"),
                           orientation=row("orientation"), joints=row("joints"),
                           angles=row("angles"))

    def at(self, t: float) -> ReplayFrame:
        """The interpolated state at time t (clamped to the log)."""
        return self._frame(self._interpolate(np.array([t], dtype=np.float64)), 0)

    def _span(self, rate_hz: float, start: float | None, end: float | None) -> tuple[float, int]:
        """The first time and the number of frames at rate_hz up to the last; ValueError naming
        the argument when one is not a finite number or the frames cannot be counted."""
        values = {}
        for name, value, default in (("rate_hz", rate_hz, None), ("start", start, self.start),
                                     ("end", end, self.end)):
            try:
                values[name] = default if value is None else float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name}: expected a number, got {value!r}") from None
            if not math.isfinite(values[name]):
                raise ValueError(f"{name}: expected a finite number, got {value!r}")
        rate, first, last = values["rate_hz"], values["start"], values["end"]
        if not rate > 0:
            raise ValueError(f"rate_hz: expected > 0, got {rate_hz}")
        span = (last - first) * rate
        if not math.isfinite(span):
            raise ValueError(f"rate_hz: {rate_hz!r} Hz over {last - first!r} s is more frames "
                             "than can be counted")
        # The small epsilon keeps a frame that lands on `last` up to rounding.
        return first, max(math.floor(span + 1e-9) + 1, 0)

    def frames(self, rate_hz: float, start: float | None = None,
               end: float | None = None) -> Iterator[ReplayFrame]:
        """Interpolated frames at start, start + 1/rate_hz, ... up to end (default: the whole log).

        The hook for hand-grid conversion: each frame carries raw sensors or angles or joints,
        and the pose.
        """
        first, count = self._span(rate_hz, start, end)
        for chunk in range(0, count, FRAME_CHUNK):
            steps = np.arange(chunk, min(chunk + FRAME_CHUNK, count), dtype=np.float64)
            arrays = self._interpolate(first + steps / rate_hz)
            for j in range(len(steps)):
                yield self._frame(arrays, j)

    def play(self, rate_hz: float, *, realtime: bool = False,
             speed: float = 1.0) -> Iterator[tuple[float, ReplayFrame]]:
        """(time, frame) at rate_hz from the cursor to the end; the cursor follows. realtime paces
        the frames by the host clock (speed > 1 plays faster)."""
        if not speed > 0:
            raise ValueError(f"speed: expected > 0, got {speed}")
        origin_log, origin_wall = self._cursor, time.monotonic()
        for frame in self.frames(rate_hz, start=self._cursor):
            if realtime:
                delay = origin_wall + (frame.time - origin_log) / speed - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self._cursor = frame.time
            yield frame.time, frame

    def _from_header(self, field: str, build: Any) -> Any:
        """build(header[field]), a LogFormatError naming the file and the field where the
        header's JSON does not describe one (wrong fields, types or values)."""
        try:
            return build(self.log.header[field])
        except (TypeError, ValueError, KeyError, IndexError) as exc:
            raise LogFormatError(self.log.path or "log", None, f"header: {field}: {exc}") from None

    def hand(self, model=None, calibration=None):
        """The hand model and calibration for this log: the given ones, else the header's, else
        the defaults (an average hand of the log's hand, `GloveLog.hand`: a header's hand model
        without a handedness is of that hand; the default calibration for its sensor count)."""
        from ..hand import Calibration, HandModel

        header = self.log.header
        if model is None:
            try:
                side = self.log.hand
            except ValueError as exc:
                raise LogFormatError(self.log.path or "log", None, f"header: {exc}") from None
            model = self._from_header(
                "hand_model", lambda fields: HandModel.from_dict({"handedness": side, **fields})) \
                if header.get("hand_model") else HandModel(handedness=side)
        if calibration is None and self.log.kind == "glove":
            calibration = self._from_header("calibration", Calibration.from_dict) \
                if header.get("calibration") else Calibration.default(self.log.sensors)
        if calibration is not None and self.log.kind == "glove" and \
                calibration.sensors != self.log.sensors:
            raise ValueError(f"calibration: has {calibration.sensors} sensors, the log "
                             f"{self.log.sensors}")
        return model, calibration

    def grids_at(self, times, *, model=None, calibration=None) -> np.ndarray:
        """(m, 5, 5, 3) hand grids in millimetres at the times (m,), vectorised: glove logs
        through the calibration and hand model, angle logs through the hand model, both placed
        by the wrist pose where there is one (in the hand frame where there is none); joint logs
        mapped onto the grid. A tracker log has no hand: ValueError."""
        from ..hand import UNIT_MM
        from ..joint_layouts import joints_to_grid

        name, kind = self.log.path or "log", self.log.kind
        if kind == "tracker":
            raise ValueError(f"{name}: a tracker log holds wrist poses, no hand: it has no hand "
                             "grids (Replay.at gives the pose; pair it with a glove, angle or "
                             "joints log for a hand)")
        arrays = self._interpolate(np.atleast_1d(np.asarray(times, dtype=np.float64)))
        model, calibration = self.hand(model, calibration)
        units = self.log.units
        if units not in UNIT_MM:
            raise ValueError(f"{name}: units {units!r} are not one of {', '.join(UNIT_MM)}")
        if kind == "joints":
            return joints_to_grid(arrays["joints"], self.log.layout) * UNIT_MM[units]
        if kind == "angles":
            if arrays["angles"] is None:
                raise ValueError(f"{name}: an angle log without angles")
            angles = arrays["angles"]
        else:
            angles = calibration.angles(arrays["raw"])
        grids = model.grid(angles)
        position, orientation = arrays["position"], arrays["orientation"]
        if position is not None:
            posed = ~np.isnan(position).any(axis=1) & ~np.isnan(orientation).any(axis=1)
            if posed.any():
                grids[posed] = model.place(grids[posed], position[posed], orientation[posed],
                                           units=units)
        return grids

    def grids(self, rate_hz: float, start: float | None = None, end: float | None = None, *,
              model=None, calibration=None) -> Iterator[tuple[float, np.ndarray]]:
        """(time, (5, 5, 3) grid in mm) at rate_hz from start to end (default: the whole log),
        computed in vectorised chunks: the iterator of hand grids for batch use."""
        first, count = self._span(rate_hz, start, end)
        model, calibration = self.hand(model, calibration)
        for chunk in range(0, count, FRAME_CHUNK):
            ts = first + np.arange(chunk, min(chunk + FRAME_CHUNK, count)) / rate_hz
            for t, grid in zip(ts, self.grids_at(ts, model=model, calibration=calibration)):
                yield float(t), grid

    def __iter__(self) -> Iterator[tuple[float, ReplayFrame]]:
        """(time, recorded sample) from the cursor on; the cursor follows."""
        first = int(np.searchsorted(self.times, self._cursor, side="left"))
        for i in range(first, len(self.times)):
            self._cursor = float(self.times[i])
            yield self._cursor, self.sample(i)
