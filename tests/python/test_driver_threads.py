"""The drivers' caller side under concurrency: several threads call `drain()`, `latest()` and
`stats` on one driver while it reads a real stream from its emulator on a pseudo-terminal.

Every record the emulator sends is different (a counter: in the glove's first two sensor bytes,
in the tracker's x position), so each decoded sample can be matched to exactly one sent record:
no sample may be delivered twice, none may be lost between the reader thread's buffer and the
threads draining it, and `latest()` may never go backwards.
"""

from __future__ import annotations

import os
import threading
import time

import pytest

from handsculpt.devices.cyberglove import CyberGlove
from handsculpt.emulate.cyberglove import CyberGloveEmulator
from handsculpt.emulate.fastrak import FastrakEmulator
from handsculpt.devices.fastrak import Fastrak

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


class CountingPose:
    """Tracker record k: x = k cm (exact in the binary records' float32), a fixed rest."""

    def __init__(self):
        self.count = 0

    def __call__(self, t: float):
        self.count += 1
        return (float(self.count), -5.0, 20.0), (0.0, 0.0, 0.0)


def cyberglove(tmp_path):
    """(emulator, driver, key of a decoded sample, keys of the records sent, in order)."""
    emulator = CyberGloveEmulator(SENSORS, link=str(tmp_path / "glove"), rate=RATE_HZ,
                                  max_rate=2 * RATE_HZ)
    emulator.set_raw(CountingSource())
    driver = CyberGlove(emulator.path, rate=RATE_HZ, timeout=0.5)

    def sent():
        return [record.raw for record in emulator.sent_records()]

    return emulator, driver, lambda sample: bytes(sample.raw), sent


def fastrak(tmp_path):
    emulator = FastrakEmulator(str(tmp_path / "tracker"), rate_hz=RATE_HZ,
                               poses={1: CountingPose()})
    driver = Fastrak(emulator.path, binary=True)

    def sent():
        return [float(record.position[0]) for record in emulator.sent]

    return emulator, driver, lambda sample: float(sample.position[0]), sent


@pytest.mark.parametrize("make", [cyberglove, fastrak])
def test_concurrent_drain_and_latest_lose_and_repeat_nothing(tmp_path, make):
    emulator, driver, key, sent_keys = make(tmp_path)
    with emulator, driver:
        assert driver.wait_for_sample(5.0, after=0) is not None, driver.stats.last_error
        done = threading.Event()
        drained: list[list] = [[] for _ in range(DRAINERS)]
        seen: list[list] = [[] for _ in range(READERS)]

        def drainer(out):
            while not done.is_set():
                out += driver.drain()

        def reader(out):
            while not done.is_set():
                sample = driver.latest()
                if sample is not None and (not out or out[-1] is not sample):
                    out.append(sample)

        def watcher():
            start = driver.stats.samples
            deadline = time.monotonic() + 20.0
            while driver.stats.samples < start + RECORDS and time.monotonic() < deadline:
                time.sleep(0.01)
            done.set()

        targets = [lambda o=o: drainer(o) for o in drained]
        targets += [lambda o=o: reader(o) for o in seen]
        errors = run_threads(targets + [watcher])
    # The reader thread has stopped: what it buffered last is still there, once.
    rest = driver.drain()
    stats = driver.stats
    assert errors == []
    assert stats.corrupt_frames == 0 and stats.samples >= RECORDS

    keys = sent_keys()
    sent = {k: i for i, k in enumerate(keys)}
    assert len(sent) == len(keys)                  # the records really all differ

    def positions(samples):
        found = [sent.get(key(s)) for s in samples]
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
    assert sum(1 for samples in drained if samples) >= 2    # the drainers really raced
    # latest() only ever moves forwards, through samples that were delivered.
    delivered = set(everything)
    for samples in seen:
        got = positions(samples)
        assert len(got) > 1
        assert got == sorted(got) and set(got) <= delivered
