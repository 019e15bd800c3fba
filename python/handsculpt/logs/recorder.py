"""Recording live sources: Recorder drains a glove or network source (and optionally a tracker)
into a LogWriter on a thread, one hand or two."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Any

from ..background import Background
from ..devices.base import TrackerSample
from .format import DEFAULT_HAND
from .writer import LogWriter


class Recorder:
    """Drains a live source (and optionally a tracker) into a LogWriter on a thread.

    source: any object with drain() returning GloveSample or JointsSample (a LiveSource).
    tracker: optional object with drain() returning TrackerSample (a tracker LiveSource, or an
    OscHand's `wrist` channel); each sample gets the pose of the tracker sample nearest in time if
    that is within `max_tracker_age` seconds, else no pose. station: keep only that tracker station.
    The writer stays open; the caller closes it. stop() re-raises an error the thread met.

    Two hands: a source whose samples carry `.hand` ("left"/"right"; None is right) records
    into a two-hand writer (LogWriter(hands=("left", "right"))), each sample as its hand's. Into
    a one-hand writer only that hand's samples (and those naming none) go; the others are counted
    in `samples_other_hand`. station may then be {hand: station}: each hand's samples get the
    poses of its own station; tracker samples that carry `.hand` pair with that hand's samples
    only; the others pair with either hand's.
    """

    # Most tracker samples kept for pairing (older ones also go once out of reach in time).
    TRACKER_HISTORY = 4096

    def __init__(self, writer: LogWriter, source: Any, tracker: Any = None, *,
                 station: int | Mapping[str, int] | None = None, max_tracker_age: float = 0.1,
                 poll_interval: float = 0.005):
        self.writer = writer
        self.source = source
        self.tracker = tracker
        self.station = station
        self.max_tracker_age = float(max_tracker_age)
        self.poll_interval = float(poll_interval)
        self.samples_recorded = 0
        self.samples_other_hand = 0
        self.error: BaseException | None = None
        # Tracker samples kept for pairing, per hand (None: for any hand).
        self._recent: dict[str | None, deque] = {}
        self._writer = Background(self._run, "handsculpt-recorder")

    def __enter__(self) -> "Recorder":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._writer.running

    def start(self) -> "Recorder":
        self._writer.start()
        return self

    def stop(self) -> None:
        """Records what is still buffered, stops the thread; re-raises the thread's error."""
        self._writer.stop()
        if self.error is not None:
            error, self.error = self.error, None
            raise error

    def _tracker_hand(self, sample: TrackerSample) -> tuple[bool, str | None]:
        """(keep the tracker sample, the hand it is for or None for any)."""
        if isinstance(self.station, Mapping):
            hands = [hand for hand, station in self.station.items() if station == sample.station]
            return bool(hands), hands[0] if hands else None
        keep = self.station is None or sample.station == self.station
        return keep, getattr(sample, "hand", None)

    def _nearest_pose(self, t: float, hand: str | None) -> TrackerSample | None:
        # Source samples come in time order, so tracker samples too old for this one are too old
        # for every later one.
        recent = self._recent.get(hand) or self._recent.get(None)
        if not recent:
            return None
        while recent and recent[0].time < t - self.max_tracker_age:
            recent.popleft()
        best = None
        for sample in recent:
            if best is None or abs(sample.time - t) < abs(best.time - t):
                best = sample
        if best is None or abs(best.time - t) > self.max_tracker_age:
            return None
        return best

    def record_pending(self) -> int:
        """Writes what the sources hold now; returns the number of samples written."""
        if self.tracker is not None:
            for sample in self.tracker.drain():
                keep, hand = self._tracker_hand(sample)
                if keep:
                    if hand not in self._recent:
                        self._recent[hand] = deque(maxlen=self.TRACKER_HISTORY)
                    self._recent[hand].append(sample)
        count = 0
        one_hand = len(self.writer.hands) == 1
        for sample in self.source.drain():
            hand = getattr(sample, "hand", None)
            if one_hand and hand is not None and hand != self.writer.hands[0]:
                self.samples_other_hand += 1
                continue
            hand = hand or DEFAULT_HAND
            self.writer.write_sample(sample, self._nearest_pose(sample.time, hand),
                                     hand=hand if not one_hand else None)
            count += 1
        self.samples_recorded += count
        return count

    def _run(self) -> None:
        try:
            while not self._writer.stopping.wait(self.poll_interval):
                self.record_pending()
            self.record_pending()
        except BaseException as exc:  # handed to stop(), which re-raises it on the caller's thread
            self.error = exc
