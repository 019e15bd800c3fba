"""addon/feeds/ without Blender: open_feed picks one class per source kind and hand count, a
feed gives {hand: grid} (one hand is a mapping with one key), and a new kind plugs in as one
class in the table."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_platforms import _load_addon_feeds

from handsculpt.devices.simulated_pair import SimulatedPair

# Seconds to wait for the simulated glove's first record (it sends at 100 Hz).
FIRST_SAMPLE_S = 5.0


@pytest.fixture
def feeds(monkeypatch):
    return _load_addon_feeds(monkeypatch)


def _config(feeds, kind="SIMULATED", hands=("right",), **settings):
    return feeds.FeedConfig(feeds.SourceConfig(kind=kind, **settings), hands=hands)


def _first_grids(feed):
    deadline = time.monotonic() + FIRST_SAMPLE_S
    while time.monotonic() < deadline:
        grids = feed.grids(time.monotonic(), drain=False)
        if grids:
            return grids
        time.sleep(0.01)
    raise AssertionError(f"{feed.kind}: no sample in {FIRST_SAMPLE_S} s")


def test_one_simulated_hand_is_a_mapping_with_one_key_that_follows_the_pose(feeds):
    feed = feeds.open_feed(_config(feeds, hands=("left",), gesture="fist", blend=0.5))
    try:
        assert type(feed) is feeds.SimulatedFeed and feed.hands == ("left",)
        grids = _first_grids(feed)
        assert list(grids) == ["left"]
        np.testing.assert_allclose(grids["left"], feeds.simulated_grid(
            "fist", 0.5, feeds.SourceConfig("SIMULATED").model()), atol=1e-6)
        feed.follow(_config(feeds, hands=("left",), gesture="fist", blend=1.0))
        time.sleep(0.1)
        np.testing.assert_allclose(_first_grids(feed)["left"], feeds.simulated_grid(
            "fist", 1.0, feeds.SourceConfig("SIMULATED").model()), atol=1e-6)
    finally:
        feed.stop()


def test_the_simulated_pair_is_held_at_the_blend_point(feeds):
    config = _config(feeds, hands=("left", "right"))
    config.sequence_point = 0.25
    feed = feeds.open_feed(config)
    try:
        assert type(feed) is feeds.SimulatedPairFeed
        pair = SimulatedPair.default()
        expected = pair.grids_at(0.25 * pair.duration)
        grids = feed.grids(time.monotonic())
        assert list(grids) == ["left", "right"]
        for hand in grids:
            np.testing.assert_allclose(grids[hand], expected[hand])
        assert feed.seen("left") is not None and feed.seen("right") is not None
    finally:
        feed.stop()


def test_kinds_without_a_feed_are_refused(feeds):
    with pytest.raises(ValueError, match=r"^source: 'LOG' is not a live device"):
        feeds.open_feed(_config(feeds, kind="LOG"))
    with pytest.raises(ValueError, match=r"^armature: one hand only"):
        feeds.open_feed(_config(feeds, kind="ARMATURE", hands=("left", "right")))


def test_a_new_kind_is_one_feed_class_in_the_table(feeds, monkeypatch):
    grid = np.arange(75, dtype=np.float64).reshape(5, 5, 3)

    class Still(feeds.Feed):
        kind = "STILL"

        @classmethod
        def open(cls, config):
            return cls(config.hands, None)

        def grids(self, now, drain=True):
            return {self.hands[0]: grid}

    monkeypatch.setitem(feeds.HAND_FEEDS, Still.kind, Still)
    feed = feeds.open_feed(_config(feeds, kind="STILL"))
    assert type(feed) is Still and feed.rate_hz == feeds.DEFAULT_RATE_HZ
    assert feed.grids(0.0) == {"right": grid} and feed.status() is None and feed.error() is None
    feed.stop()


# --- the timeline ----------------------------------------------------------------------------

class _Replay:
    """Stands in for a logs.Replay: its grid is the log time it was asked for, everywhere."""

    start = 100.0

    def grids_at(self, t):
        return np.full((len(t), 5, 5, 3), t[:, None, None, None])


def test_the_timeline_feed_of_each_kind(feeds):
    assert feeds.open_feed(_config(feeds, kind="GLOVE"), timeline=True) is None   # connect it
    assert feeds.open_feed(_config(feeds, kind="OSC", hands=("left", "right")),
                           timeline=True) is None
    with pytest.raises(ValueError, match=r"^armature: one hand only"):
        feeds.open_feed(_config(feeds, kind="ARMATURE", hands=("left", "right")), timeline=True)
    held = feeds.open_feed(_config(feeds, gesture="fist", blend=0.5), timeline=True)
    assert type(held) is feeds.HeldSimulatedFeed and held.overrides_session
    np.testing.assert_allclose(held.grids(3.0)["right"], feeds.simulated_grid(
        "fist", 0.5, feeds.SourceConfig("SIMULATED").model()))
    pair = feeds.open_feed(_config(feeds, hands=("left", "right"), blend=0.25), timeline=True)
    assert type(pair) is feeds.HeldSimulatedPairFeed and not pair.overrides_session
    expected = SimulatedPair.default().grids_at(0.25 * SimulatedPair.default().duration)
    np.testing.assert_allclose(pair.grids(0.0)["left"], expected["left"])


def test_log_replay_takes_the_timelines_time(feeds):
    config = _config(feeds, kind="LOG")
    config.open_log, config.timeline_offset_s = _Replay, -0.5
    feed = feeds.open_feed(config, timeline=True)
    assert type(feed) is feeds.LogFeed and feed.follows_timeline
    # The log's start, plus the offset, plus the timeline's time.
    np.testing.assert_allclose(feed.grids(2.0)["right"], 101.5)
    np.testing.assert_allclose(feed.grids(3.0)["right"], 102.5)
    assert not feeds.connects("LOG") and feeds.connects("ARMATURE")
    assert feeds.kind_feed("LOG") is feeds.LogFeed and feeds.kind_feed("nothing") is feeds.Feed
