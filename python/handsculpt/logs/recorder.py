"""Recording live sources: Recorder drains a glove or network source (and optionally a tracker)
into a LogWriter on a thread."""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

from ..devices.base import TrackerSample
from .writer import LogWriter


class Recorder:
    """Drains a live source (and optionally a tracker) into a LogWriter on a thread.

    source: any object with drain() returning GloveSample or JointsSample (a LiveSource).
    tracker: optional object with drain() returning TrackerSample (a tracker LiveSource, or an
    OscHand's `wrist` channel); each sample gets the pose of the tracker sample nearest in time if
    that is within `max_tracker_age` seconds, else no pose. station: keep only that tracker station.
    The writer stays open; the caller closes it. stop() re-raises an error the thread met.
    """

    # Most tracker samples kept for pairing (older ones also go once out of reach in time).
    TRACKER_HISTORY = 4096

    def __init__(self, writer: LogWriter, source: Any, tracker: Any = None, *,
                 station: int | None = None, max_tracker_age: float = 0.1,
                 poll_interval: float = 0.005):
        self.writer = writer
        self.source = source
        self.tracker = tracker
        self.station = station
        self.max_tracker_age = float(max_tracker_age)
        self.poll_interval = float(poll_interval)
        self.samples_recorded = 0
        self.error: BaseException | None = None
        self._recent: deque = deque(maxlen=self.TRACKER_HISTORY)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> "Recorder":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> "Recorder":
        if self.running:
            return self
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True, name="handsculpt-recorder")
        self._thread.start()
        return self

    def stop(self) -> None:
        """Records what is still buffered, stops the thread; re-raises the thread's error."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join()
        if self.error is not None:
            error, self.error = self.error, None
            raise error

    def _nearest_pose(self, t: float) -> TrackerSample | None:
        # Source samples come in time order, so tracker samples too old for this one are too old
        # for every later one.
        while self._recent and self._recent[0].time < t - self.max_tracker_age:
            self._recent.popleft()
        best = None
        for sample in self._recent:
            if best is None or abs(sample.time - t) < abs(best.time - t):
                best = sample
        if best is None or abs(best.time - t) > self.max_tracker_age:
            return None
        return best

    def record_pending(self) -> int:
        """Writes what the sources hold now; returns the number of samples written."""
        if self.tracker is not None:
            for sample in self.tracker.drain():
                if self.station is None or sample.station == self.station:
                    self._recent.append(sample)
        count = 0
        for sample in self.source.drain():
            self.writer.write_sample(sample, self._nearest_pose(sample.time))
            count += 1
        self.samples_recorded += count
        return count

    def _run(self) -> None:
        try:
            while not self._stop.wait(self.poll_interval):
                self.record_pending()
            self.record_pending()
        except BaseException as exc:  # handed to stop(), which re-raises it on the caller's thread
            self.error = exc
