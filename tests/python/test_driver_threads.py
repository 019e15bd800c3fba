"""The drivers' caller side under concurrency: several threads call `drain()`, `latest()` and
`stats` on one driver while it reads a real stream from its emulator on a pseudo-terminal.

Every record the emulator sends is different (a counter in the first two sensor bytes), so each
decoded sample can be matched to exactly one sent record: no sample may be delivered twice, none
may be lost between the reader thread's buffer and the threads draining it, and `latest()` may
never go backwards.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from handsculpt.devices.cyberglove import CyberGlove
from handsculpt.devices.emulate.cyberglove import CyberGloveEmulator

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")

SENSORS = 22
# Records per second: the emulator's ceiling is raised so that the stream is dense.
RATE_HZ = 400.0
# Records the threads must see go by before they stop (about a second of streaming).
RECORDS = 400
DRAINERS, READERS = 3, 3


class CountingSource:
    """Record k: bytes 0 and 1 count k in base 255 (values 1..255), the rest a pattern."""

    def __init__(self):
        self.count = 0

    def __call__(self, t: float) -> list[int]:
        self.count += 1
        k = self.count
        values = [(k * 7 + i * 13) % 255 + 1 for i in range(SENSORS)]
        values[0], values[1] = k % 255 + 1, (k // 255) % 255 + 1
        return values


def run_threads(targets) -> list[BaseException]:
    """Runs each target on its own thread until all return; the exceptions they raised."""
    errors: list[BaseException] = []

    def guarded(target):
        try:
            target()
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            errors.append(exc)

    threads = [threading.Thread(target=guarded, args=(t,)) for t in targets]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30.0)
    assert not any(thread.is_alive() for thread in threads), "a thread hung"
    return errors


def test_concurrent_drain_and_latest_lose_and_repeat_nothing(tmp_path):
    emulator = CyberGloveEmulator(SENSORS, link=str(tmp_path / "glove"), rate=RATE_HZ,
                                  max_rate=2 * RATE_HZ)
    emulator.set_raw(CountingSource())
    with emulator, CyberGlove(emulator.path, rate=RATE_HZ, timeout=0.5) as glove:
        assert glove.wait_for_sample(5.0, after=0) is not None, glove.stats.last_error
        done = threading.Event()
        drained: list[list] = [[] for _ in range(DRAINERS)]
        seen: list[list] = [[] for _ in range(READERS)]

        def drainer(out):
            while not done.is_set():
                out += glove.drain()

        def reader(out):
            while not done.is_set():
                sample = glove.latest()
                if sample is not None and (not out or out[-1] is not sample):
                    out.append(sample)

        def watcher():
            start = glove.stats.samples
            deadline = time.monotonic() + 20.0
            while glove.stats.samples < start + RECORDS and time.monotonic() < deadline:
                time.sleep(0.01)
            done.set()

        targets = [lambda o=o: drainer(o) for o in drained]
        targets += [lambda o=o: reader(o) for o in seen]
        errors = run_threads(targets + [watcher])
    # The reader thread has stopped: what it buffered last is still there, once.
    rest = glove.drain()
    stats = glove.stats
    assert errors == []
    assert stats.corrupt_frames == 0 and stats.samples >= RECORDS

    sent = {record.raw: i for i, record in enumerate(emulator.sent_records())}
    assert len(sent) == len(emulator.sent_records())       # the records really all differ

    def positions(samples):
        found = [sent.get(bytes(s.raw)) for s in samples]
        assert None not in found, "a sample the emulator never sent"
        return found

    # Each drainer got its samples in order; together, with the rest, each sample exactly once.
    for samples in drained:
        got = positions(samples)
        assert got == sorted(got)
    everything = sorted(positions([s for samples in drained for s in samples] + rest))
    assert len(everything) == len(set(everything)), "a sample was drained twice"
    assert len(everything) + stats.dropped_samples == stats.samples
    # The buffer never filled (the drainers kept it empty), so nothing is missing in between.
    assert stats.dropped_samples == 0
    assert everything == list(range(everything[0], everything[0] + len(everything)))
    assert all(len(samples) > 0 for samples in drained)     # every drainer really drained
    # latest() only ever moves forwards, through samples that were delivered.
    delivered = set(everything)
    for samples in seen:
        got = positions(samples)
        assert len(got) > 1
        assert got == sorted(got) and set(got) <= delivered
        assert all(s.raw.dtype == np.uint8 and s.raw.shape == (SENSORS,) for s in samples)
