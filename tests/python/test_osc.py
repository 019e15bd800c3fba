"""Hand joints over OSC: loopback round trips, the layout-to-grid mapping, malformed packets."""

from __future__ import annotations

import socket
import struct
import time

import numpy as np
import pytest
from pythonosc import osc_bundle_builder, osc_message_builder

from handsculpt.devices.base import JointsSample, TrackerSample
from handsculpt.devices.osc import OscHand, OscSender, joints_to_grid

# Seconds to wait for a datagram on loopback before calling the test failed.
ARRIVAL = 2.0


@pytest.fixture
def hand():
    source = OscHand(port=0)
    source.start()
    assert source.wait_listening(ARRIVAL), source.stats.last_error
    yield source
    source.stop()


@pytest.fixture
def sender(hand):
    with OscSender(port=hand.port) as client:
        yield client


def random_joints(rng: np.random.Generator, count: int) -> np.ndarray:
    # Coordinates of a hand in millimetres, with digits float32 cannot hold.
    return rng.normal(scale=80.0, size=(count, 3))


def arrived(source: OscHand, count: int = 1):
    """The latest sample once `count` samples arrived in all, else None.

    (LiveSource.wait_for_sample waits for a sample newer than the call, and on loopback the
    datagram can beat the call.)"""
    deadline = time.monotonic() + ARRIVAL
    while time.monotonic() < deadline:
        if source.stats.samples >= count:
            return source.latest()
        time.sleep(0.002)
    return None


def as_float32(values: np.ndarray) -> np.ndarray:
    return values.astype(np.float32).astype(np.float64)


# --- loopback round trips -------------------------------------------------------------------------


@pytest.mark.parametrize("per_layout_address", [False, True])
@pytest.mark.parametrize("layout, count", [("mediapipe21", 21), ("openxr26", 26), ("grid5x5", 25)])
def test_joints_round_trip_exact_to_float32(hand, sender, rng, layout, count, per_layout_address):
    joints = random_joints(rng, count)
    sender.send_joints(joints, layout, per_layout_address=per_layout_address)
    sample = arrived(hand)
    assert isinstance(sample, JointsSample)
    assert sample.layout == layout
    assert sample.joints.shape == (count, 3)
    np.testing.assert_array_equal(sample.joints, as_float32(joints))
    # The data really needed float32 rounding, so the equality above says something.
    assert not np.array_equal(sample.joints, joints)
    assert hand.stats.corrupt_frames == 0


def test_doubles_round_trip_exactly(hand, rng):
    joints = random_joints(rng, 21)
    with OscSender(port=hand.port, double=True) as sender:
        sender.send_joints(joints, "mediapipe21")
        sample = arrived(hand)
    np.testing.assert_array_equal(sample.joints, joints)


def test_samples_keep_their_order_and_arrive_timestamped(hand, sender, rng):
    sent = [random_joints(rng, 21) for _ in range(20)]
    before = time.monotonic()
    for joints in sent:
        sender.send_joints(joints, "mediapipe21")
    deadline = time.monotonic() + ARRIVAL
    received = []
    while len(received) < len(sent) and time.monotonic() < deadline:
        received += hand.drain()
        time.sleep(0.005)
    assert len(received) == len(sent)
    for got, joints in zip(received, sent):
        np.testing.assert_array_equal(got.joints, as_float32(joints))
    times = [s.time for s in received]
    assert times == sorted(times) and before <= times[0] <= time.monotonic()


def test_grid_with_wrist_in_one_bundle(hand, sender, rng):
    grid = rng.normal(scale=50.0, size=(5, 5, 3))
    position = np.array([12.25, -3.5, 40.125])
    orientation = np.array([2.0, 0.0, 0.0, 2.0])  # not unit: the receiver normalises it
    sender.send_grid(grid, wrist=(position, orientation))
    sample = arrived(hand)
    np.testing.assert_array_equal(hand.latest_grid(), as_float32(grid))
    np.testing.assert_array_equal(joints_to_grid(sample.joints, sample.layout), as_float32(grid))
    wrist = hand.wrist.latest()
    assert wrist is not None and wrist.station == 0
    np.testing.assert_array_equal(wrist.position, position)  # exactly representable in float32
    np.testing.assert_allclose(wrist.orientation, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    assert len(hand.wrist.drain()) == 1 and hand.wrist.drain() == []


def test_wrist_alone_makes_no_joints_sample(hand, sender, rng):
    sender.send_wrist([1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0])
    sender.send_joints(random_joints(rng, 21), "mediapipe21")
    assert arrived(hand) is not None
    assert hand.stats.samples == 1
    np.testing.assert_array_equal(hand.wrist.latest().position, [1.0, 2.0, 3.0])


def test_camera_status_is_a_side_channel_not_a_sample_nor_corrupt(hand, sender, rng):
    """The tracker's once-a-second status lands on camera_status with its four figures (exact
    float32 values here), makes no JointsSample and counts as nothing bad; the newest wins."""
    assert hand.camera_status is None
    before = time.monotonic()
    sender.send_camera_status(29.5, 0.75, 23.25, True)
    sender.send_camera_status(30.5, 0.625, 21.5, False)
    sender.send_joints(random_joints(rng, 21), "mediapipe21")
    assert arrived(hand) is not None           # sent last on the same socket: read last
    status = hand.camera_status
    assert (status.fps, status.detection, status.latency_ms, status.hand) == \
        (30.5, 0.625, 21.5, False)
    assert before <= status.time <= time.monotonic()
    assert hand.stats.samples == 1 and hand.stats.corrupt_frames == 0
    assert status.summary() == "camera 30 fps · 62% detected · 22 ms · no hand"
    sender.send_camera_status(30.0, 1.0, 20.0, True)
    deadline = time.monotonic() + ARRIVAL
    while hand.camera_status is status and time.monotonic() < deadline:
        time.sleep(0.002)
    assert hand.camera_status.hand and "no hand" not in hand.camera_status.summary()


def test_scale_multiplies_coordinates():
    with OscHand(port=0, scale=1000.0) as hand:
        assert hand.wait_listening(ARRIVAL)
        with OscSender(port=hand.port) as sender:
            sender.send_joints(np.full((21, 3), 0.25), "mediapipe21")
            sample = arrived(hand)
    np.testing.assert_array_equal(sample.joints, np.full((21, 3), 250.0))


def test_bridging_another_sources_samples(hand, sender, rng):
    joints = random_joints(rng, 26)
    tracker = TrackerSample(time=5.0, station=3, position=np.array([1.5, 2.5, 3.5]),
                            orientation=np.array([0.0, 0.0, 1.0, 0.0]))
    sender.send_sample(JointsSample(time=5.0, joints=joints, layout="openxr26"), tracker)
    sample = arrived(hand)
    assert sample.layout == "openxr26"
    np.testing.assert_array_equal(sample.joints, as_float32(joints))
    np.testing.assert_array_equal(hand.wrist.latest().orientation, [0.0, 0.0, 1.0, 0.0])


def test_a_busy_port_is_reported_not_raised(hand):
    second = OscHand(port=hand.port).start()
    try:
        assert not second.wait_listening(0.3)
        assert "open failed" in second.stats.last_error
    finally:
        second.stop()


def test_sender_rejects_wrong_shapes():
    with OscSender(port=9) as sender:
        with pytest.raises(ValueError, match=r"\(21, 3\)"):
            sender.send_joints(np.zeros((20, 3)), "mediapipe21")
        with pytest.raises(ValueError, match="layout"):
            sender.send_joints(np.zeros((21, 3)), "leapmotion")
        with pytest.raises(ValueError, match="quaternion"):
            sender.send_wrist([0, 0, 0], [1, 0, 0])


# --- malformed packets ----------------------------------------------------------------------------


def message(address: str, *args, types: str | None = None) -> bytes:
    builder = osc_message_builder.OscMessageBuilder(address=address)
    for k, arg in enumerate(args):
        builder.add_arg(arg, None if types is None else types[k])
    return builder.build().dgram


def good_joints() -> bytes:
    return message("/handsculpt/joints", "mediapipe21", *([1.0] * 63))


def bad_bundle() -> bytes:
    builder = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
    empty = osc_message_builder.OscMessageBuilder("/handsculpt/joints/openxr26").build()
    builder.add_content(empty)
    return builder.build().dgram


MALFORMED = {
    "garbage": b"\xde\xad\xbe\xef" * 5,
    "empty": b"",
    "cut off": good_joints()[:-10],
    "no layout": message("/handsculpt/joints", *([1.0] * 63)),
    "unknown layout": message("/handsculpt/joints", "leap22", *([1.0] * 66)),
    "unknown layout address": message("/handsculpt/joints/leap22", *([1.0] * 66)),
    "too few values": message("/handsculpt/joints", "mediapipe21", *([1.0] * 62)),
    "too many values": message("/handsculpt/joints/grid5x5", *([1.0] * 76)),
    "string value": message("/handsculpt/joints", "mediapipe21", *([1.0] * 62), "x"),
    "bool value": message("/handsculpt/joints", "mediapipe21", *([1.0] * 62), True),
    "nan": message("/handsculpt/joints", "mediapipe21", *([1.0] * 62), float("nan")),
    "infinity": message("/handsculpt/joints/mediapipe21", *([1.0] * 62), float("inf"),
                        types="d" * 63),
    "unknown address": message("/other/thing", 1.0),
    "unknown hand": message("/handsculpt/Right/joints", "mediapipe21", *([1.0] * 63)),
    "unknown hand wrist": message("/handsculpt/both/wrist", 1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0),
    "short wrist": message("/handsculpt/wrist", 1.0, 2.0, 3.0, 1.0, 0.0, 0.0),
    "zero quaternion": message("/handsculpt/wrist", 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0),
    "bundle of bad": bad_bundle(),
    "empty bundle": b"#bundle\x00" + b"\x00" * 7 + b"\x01",
    "short status": message("/handsculpt/camera/status", 30.0, 0.9, 25.0),
    "status detection past 1": message("/handsculpt/camera/status", 30.0, 1.5, 25.0, 1.0),
    "status negative latency": message("/handsculpt/camera/status", 30.0, 0.5, -1.0, 1.0),
    "status hand 0.5": message("/handsculpt/camera/status", 30.0, 0.5, 25.0, 0.5),
    "status nan fps": message("/handsculpt/camera/status", float("nan"), 0.5, 25.0, 1.0),
}


def test_malformed_packets_are_counted_and_the_source_keeps_going(hand):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for dgram in MALFORMED.values():
            raw.sendto(dgram, ("127.0.0.1", hand.port))
        # Sent last on the same socket, so it is read after every malformed one.
        raw.sendto(good_joints(), ("127.0.0.1", hand.port))
        sample = arrived(hand)
    assert sample is not None and sample.layout == "mediapipe21"
    stats = hand.stats
    assert stats.corrupt_frames == len(MALFORMED)
    assert stats.samples == 1
    assert hand.running and stats.connected
    assert hand.wrist.latest() is None


@pytest.mark.parametrize("name, reason", [
    ("too few values", "needs 63 values"), ("unknown layout", "unknown layout 'leap22'"),
    ("unknown address", "unknown address '/other/thing'"), ("nan", "finite"),
    ("unknown hand", "unknown hand 'Right'"), ("unknown hand wrist", "unknown hand 'both'"),
    ("garbage", "unparsable datagram"), ("zero quaternion", "zero length"),
    ("short status", "needs 4 values"), ("status detection past 1", "detection 1.5"),
    ("status negative latency", "must not be negative"), ("status hand 0.5", "hand 0.5"),
])
def test_last_error_says_what_was_wrong(hand, name, reason):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.sendto(MALFORMED[name], ("127.0.0.1", hand.port))
        raw.sendto(good_joints(), ("127.0.0.1", hand.port))
        assert arrived(hand) is not None
    assert hand.stats.corrupt_frames == 1
    assert reason in hand.stats.last_error


def send_in_turns(hand: OscHand, dgrams: list[bytes], turn: int = 16) -> None:
    """Sends `dgrams` over loopback a few at a time, each turn followed by a good joints message
    that is waited for (so the socket's buffer never overflows and every datagram is read)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for k in range(0, len(dgrams), turn):
            wanted = hand.stats.samples + 1
            for dgram in dgrams[k:k + turn]:
                raw.sendto(dgram, ("127.0.0.1", hand.port))
            raw.sendto(good_joints(), ("127.0.0.1", hand.port))
            assert arrived(hand, wanted) is not None, hand.stats.last_error


def test_every_truncation_of_a_message_is_counted(hand):
    """A joints message cut anywhere, 1 byte short to all of it, is one bad message: none gives
    a sample (cut by 1 to 4 bytes, python-osc read the last coordinate as 0.0)."""
    whole = message("/handsculpt/joints", "mediapipe21", *([1.5] * 63))
    cuts = [whole[:n] for n in range(len(whole))]
    send_in_turns(hand, cuts)
    stats = hand.stats
    assert stats.corrupt_frames == len(cuts), stats.last_error
    assert stats.samples == -(-len(cuts) // 16)           # the good messages alone
    assert "argument 63 (f) at byte 348 needs 4 bytes, 3 left: the message is cut off" \
        in stats.last_error
    assert np.all(hand.latest().joints == 1.0)                # the good ones' values


@pytest.mark.parametrize("tail, reason", [
    (b"\0\0\0\0", "4 bytes after its 64 arguments"),
    (b"\x3f\xc0\0\0\x3f\xc0\0\0", "8 bytes after its 64 arguments"),
])
def test_bytes_after_the_arguments_are_counted(hand, tail, reason):
    send_in_turns(hand, [good_joints() + tail])
    assert hand.stats.corrupt_frames == 1 and reason in hand.stats.last_error


def test_a_bundle_element_size_not_a_multiple_of_4_makes_it_unparsable(hand):
    """OSC sizes are multiples of 4: a size of 2 more than its message (the 2 bytes there) is a
    broken bundle, said as such (not read as a message with 2 bytes after it)."""
    good = good_joints()
    size = len(good) + 2
    dgram = b"#bundle\x00" + b"\x00" * 7 + b"\x01" + size.to_bytes(4, "big") + good + b"\0\0"
    send_in_turns(hand, [dgram])
    assert hand.stats.corrupt_frames == 1
    assert f"size {size} is not a multiple of 4" in hand.stats.last_error, hand.stats.last_error


def test_an_address_whose_padding_is_cut_is_said_so(hand):
    """'/handsculpt/joints' and its NUL are 19 bytes, padded to 20: 19 bytes are the address
    cut off (not a message whose type tags are missing)."""
    send_in_turns(hand, [good_joints()[:19]])
    assert hand.stats.corrupt_frames == 1
    assert "message of 19 bytes: the address at byte 0 is cut off" in hand.stats.last_error, \
        hand.stats.last_error


def test_every_truncation_of_a_bundle_is_counted_but_at_an_elements_end(hand):
    """A bundle (joints, then wrist) cut anywhere is refused, counted once, and gives nothing:
    except cut exactly after its first element, which is a whole bundle of that one message."""
    builder = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
    joints = osc_message_builder.OscMessageBuilder("/handsculpt/left/joints/mediapipe21")
    for value in [2.5] * 63:
        joints.add_arg(value)
    builder.add_content(joints.build())
    wrist = osc_message_builder.OscMessageBuilder("/handsculpt/left/wrist")
    for value in (1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0):
        wrist.add_arg(value)
    builder.add_content(wrist.build())
    whole = builder.build().dgram
    first_end = 16 + 4 + len(joints.build().dgram)
    cuts = [whole[:n] for n in range(len(whole)) if n != first_end]
    send_in_turns(hand, cuts)
    assert hand.stats.corrupt_frames == len(cuts), hand.stats.last_error
    assert "left" not in hand.hands_seen and hand.wrist.latest() is None
    send_in_turns(hand, [whole[:first_end]])
    assert hand.stats.corrupt_frames == len(cuts)
    assert "left" in hand.hands_seen and hand.wrist.latest() is None
    assert np.all(hand.latest("left").joints == 2.5)


def test_stop_is_prompt_and_frees_the_port():
    hand = OscHand(port=0).start()
    assert hand.wait_listening(ARRIVAL)
    port = hand.port
    started = time.monotonic()
    hand.stop()
    assert time.monotonic() - started < 1.0
    assert not hand.running
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as again:
        again.bind(("127.0.0.1", port))  # raises if the source still held it


# --- layouts onto the grid ------------------------------------------------------------------------


def palm(wrist: np.ndarray, base: np.ndarray) -> np.ndarray:
    return wrist + (base - wrist) * 2.0 / 3.0


def test_mediapipe_maps_onto_the_grid(rng):
    j = rng.normal(size=(21, 3))
    w = j[0]
    expected = np.array([
        [palm(w, j[1]), j[1], j[2], j[3], j[4]],          # thumb: CMC, MCP, IP, tip
        [palm(w, j[5]), j[5], j[6], j[7], j[8]],          # index: MCP, PIP, DIP, tip
        [palm(w, j[9]), j[9], j[10], j[11], j[12]],       # middle
        [palm(w, j[13]), j[13], j[14], j[15], j[16]],     # ring
        [palm(w, j[17]), j[17], j[18], j[19], j[20]],     # little
    ])
    np.testing.assert_allclose(joints_to_grid(j, "mediapipe21"), expected, rtol=0, atol=1e-15)


def test_openxr_maps_onto_the_grid(rng):
    j = rng.normal(size=(26, 3))
    w = j[1]  # 0 is the palm centre
    expected = np.array([
        [palm(w, j[2]), j[2], j[3], j[4], j[5]],      # thumb: metacarpal=CMC, proximal, distal, tip
        [palm(w, j[7]), j[7], j[8], j[9], j[10]],     # index: proximal=MCP, intermed., distal, tip
        [palm(w, j[12]), j[12], j[13], j[14], j[15]],     # middle
        [palm(w, j[17]), j[17], j[18], j[19], j[20]],     # ring
        [palm(w, j[22]), j[22], j[23], j[24], j[25]],     # little
    ])
    np.testing.assert_allclose(joints_to_grid(j, "openxr26"), expected, rtol=0, atol=1e-15)


def test_palm_column_is_two_thirds_from_wrist_to_knuckle():
    j = np.zeros((21, 3))
    j[0] = [10.0, 0.0, 0.0]       # wrist
    j[5] = [40.0, 30.0, -60.0]    # index MCP
    grid = joints_to_grid(j, "mediapipe21")
    np.testing.assert_allclose(grid[1, 0], [30.0, 20.0, -40.0], rtol=0, atol=1e-12)


def test_openxr_palm_and_finger_metacarpals_are_unused(rng):
    j = rng.normal(size=(26, 3))
    moved = j.copy()
    moved[[0, 6, 11, 16, 21]] += 100.0
    np.testing.assert_array_equal(joints_to_grid(moved, "openxr26"), joints_to_grid(j, "openxr26"))
    moved[7] += 1.0  # the index MCP is used
    assert not np.array_equal(joints_to_grid(moved, "openxr26"), joints_to_grid(j, "openxr26"))


@pytest.mark.parametrize("layout, count", [("mediapipe21", 21), ("openxr26", 26), ("grid5x5", 25)])
def test_mapping_is_vectorised_over_frames(rng, layout, count):
    frames = rng.normal(size=(2, 3, count, 3))
    grids = joints_to_grid(frames, layout)
    assert grids.shape == (2, 3, 5, 5, 3)
    for a in range(2):
        for b in range(3):
            np.testing.assert_array_equal(grids[a, b], joints_to_grid(frames[a, b], layout))


def test_grid_layout_is_the_grid(rng):
    grid = rng.normal(size=(5, 5, 3))
    np.testing.assert_array_equal(joints_to_grid(grid.reshape(25, 3), "grid5x5"), grid)
    np.testing.assert_array_equal(joints_to_grid(grid, "grid5x5"), grid)
    # Row-major: joint 5 is the index finger's palm point.
    np.testing.assert_array_equal(joints_to_grid(grid.reshape(25, 3), "grid5x5")[1, 0],
                                  grid.reshape(25, 3)[5])


def test_mapping_rejects_wrong_shapes_and_layouts():
    with pytest.raises(ValueError, match=r"expected shape \(\.\.\., 26, 3\), got \(21, 3\)"):
        joints_to_grid(np.zeros((21, 3)), "openxr26")
    with pytest.raises(ValueError, match="layout"):
        joints_to_grid(np.zeros((21, 3)), "mediapipe")


def test_the_wire_format_is_big_endian_float32(hand):
    # A hand-made datagram, independent of python-osc's builder: address, type tags, payload.
    def padded(text: bytes) -> bytes:
        return text + b"\x00" * (4 - len(text) % 4)

    values = np.arange(63, dtype=np.float32) * 0.5
    dgram = (padded(b"/handsculpt/joints/mediapipe21") + padded(b"," + b"f" * 63)
             + struct.pack(">63f", *values))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.sendto(dgram, ("127.0.0.1", hand.port))
        sample = arrived(hand)
    np.testing.assert_array_equal(sample.joints, values.reshape(21, 3))
