"""Live sources that give both hands: OSC messages naming their hand over real UDP sockets (old
senders still taken as the receiver's hand), the address scheme, and two emulated CyberGloves with
one emulated two-station FASTRAK through real ptys, run as a HandPair. The camera's two hands are
in test_camera_tracker.py (they need MediaPipe)."""

from __future__ import annotations

import contextlib
import socket
import struct

import numpy as np
import pytest

from handsculpt import rotations as rot
from handsculpt import two_hands
from handsculpt.devices import HandPair, Rig
from handsculpt.devices.base import GloveSample, JointsSample, TrackerSample
from handsculpt.devices.cyberglove import CyberGlove
from handsculpt.emulate.cyberglove import CyberGloveEmulator
from handsculpt.emulate.fastrak import FastrakEmulator
from handsculpt.devices.fastrak import Fastrak
from handsculpt.devices.flock import FlockOfBirds
from handsculpt.devices.osc import OscHand, OscSender
from handsculpt.devices.osc_wire import Address, Malformed, read_address
from handsculpt.devices.simulated import SimulatedGlove
from handsculpt.hand import Calibration, HandModel, gesture_angles
from handsculpt.hands import HANDS, check_hand
from handsculpt.joint_layouts import joints_to_grid
from polling import wait_until  # polls until true, 2 s (ARRIVAL) by default

# Seconds to wait for a datagram on loopback, or for devices on ptys, before failing.
ARRIVAL = 2.0


def as_float32(values) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).astype(np.float32).astype(np.float64)


@pytest.fixture
def stack():
    with contextlib.ExitStack() as resources:
        yield resources


def listening(stack, **options) -> OscHand:
    source = stack.enter_context(OscHand(port=0, **options))
    assert source.wait_listening(ARRIVAL), source.stats.last_error
    return source


def hand_grids(rng) -> dict[str, np.ndarray]:
    """A left and a right hand grid, apart and with digits float32 cannot hold."""
    return {hand: HandModel(handedness=hand).grid(gesture_angles(gesture))
            + rng.normal(scale=0.3, size=(5, 5, 3)) + offset
            for hand, gesture, offset in (("left", "cup", -150.0), ("right", "pinch", 150.0))}


# --- hand ids ------------------------------------------------------------------------------------


def test_hand_ids_and_their_check():
    assert HANDS == two_hands.HANDS == ("left", "right")
    assert check_hand("left") == "left" and check_hand(None, optional=True) is None
    for bad in ("Left", "both", "", None, 1):
        with pytest.raises(ValueError, match=r"side: expected 'left' or 'right', got"):
            check_hand(bad, "side")
    # The samples' hand defaults to None: one-hand code makes them as before.
    raw = np.ones(22, np.uint8)
    assert GloveSample(0.0, raw).hand is None
    assert JointsSample(0.0, np.zeros((21, 3)), "mediapipe21").hand is None
    assert TrackerSample(0.0, 1, np.zeros(3), np.array([1.0, 0, 0, 0])).hand is None


# --- the OSC address scheme ----------------------------------------------------------------------


@pytest.mark.parametrize("address, expected", [
    ("/handsculpt/joints", Address("joints")),
    ("/handsculpt/joints/grid5x5", Address("joints", None, "grid5x5")),
    ("/handsculpt/wrist", Address("wrist")),
    ("/handsculpt/left/joints", Address("joints", "left")),
    ("/handsculpt/right/joints/openxr26", Address("joints", "right", "openxr26")),
    ("/handsculpt/left/wrist", Address("wrist", "left")),
    ("/handsculpt/camera/status", Address("camera status")),
    # The layout is the joints message's to check (as before: "unknown layout").
    ("/handsculpt/joints/leap22", Address("joints", None, "leap22")),
])
def test_addresses_name_their_kind_hand_and_layout(address, expected):
    assert read_address(address) == expected


@pytest.mark.parametrize("address, reason", [
    ("/handsculpt/Left/joints", "unknown hand 'Left', expected 'left' or 'right'"),
    ("/handsculpt/both/wrist", "unknown hand 'both'"),
    ("/handsculpt/camera/joints/mediapipe21", "unknown hand 'camera'"),
    ("/handsculpt/left", "unknown address '/handsculpt/left'"),
    ("/handsculpt/left/status", "unknown address"),
    ("/handsculpt/left/wrist/extra", "unknown address"),
    ("/handsculpt", "unknown address"),
    ("/other/left/joints", "unknown address"),
])
def test_addresses_outside_the_scheme_are_malformed(address, reason):
    with pytest.raises(Malformed, match=reason):
        read_address(address)


# --- OSC: both hands -----------------------------------------------------------------------------


@pytest.mark.parametrize("own", ["right", "left"])
def test_an_old_sender_is_the_receivers_hand(stack, rng, own):
    """A message without a hand (every sender before two hands) is the OscHand's `hand`."""
    receiver = listening(stack, **({} if own == "right" else {"hand": own}))
    grid = hand_grids(rng)[own]
    with OscSender(port=receiver.port) as sender:
        sender.send_grid(grid, wrist=([1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0]))
        assert wait_until(lambda: receiver.stats.samples == 1)
    sample = receiver.latest()
    assert sample.hand == own and receiver.latest(own) is sample
    assert receiver.latest({"left": "right", "right": "left"}[own]) is None
    assert receiver.hands_seen == (own,)
    np.testing.assert_array_equal(receiver.latest_grid(own), as_float32(grid))
    np.testing.assert_array_equal(receiver.latest_grid(), as_float32(grid))
    assert receiver.wrist.latest(own).hand == own and receiver.wrist.latest().hand == own


def test_both_hands_each_in_their_own_messages(stack, rng):
    receiver = listening(stack)
    grids = hand_grids(rng)
    with OscSender(port=receiver.port) as sender:
        sender.send_grid(grids["left"], hand="left", wrist=([1.0, 2.0, 3.0], [0, 0, 0, 2.0]))
        sender.send_joints(grids["right"].reshape(25, 3), "grid5x5", per_layout_address=True,
                           hand="right", wrist=([-1.0, -2.0, -3.0], [1.0, 0, 0, 0]))
        assert wait_until(lambda: receiver.stats.samples == 2)
    assert receiver.hands_seen == ("left", "right")
    for hand in HANDS:
        np.testing.assert_array_equal(receiver.latest_grid(hand), as_float32(grids[hand]))
        assert receiver.latest(hand).hand == hand
    # The newest of either is the right hand, sent last.
    assert receiver.latest().hand == "right"
    np.testing.assert_array_equal(receiver.wrist.latest("left").position, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(receiver.wrist.latest("left").orientation, [0, 0, 0, 1.0])
    np.testing.assert_array_equal(receiver.wrist.latest("right").position, [-1.0, -2.0, -3.0])
    assert [w.hand for w in receiver.wrist.drain()] == ["left", "right"]
    assert receiver.stats.corrupt_frames == 0


def test_both_hands_of_one_frame_in_one_bundle(stack, rng):
    """send_hands: one datagram (a bundle) with each hand's joints and wrist."""
    receiver = listening(stack, hand="left")
    grids = hand_grids(rng)
    wrists = {"right": ([4.0, 5.0, 6.0], [1.0, 0.0, 0.0, 0.0])}
    with OscSender(port=receiver.port) as sender:
        sender.send_hands({"right": grids["right"], "left": grids["left"]}, "grid5x5",
                          wrists=wrists)
        assert wait_until(lambda: receiver.stats.samples == 2)
    samples = receiver.drain()
    assert [s.hand for s in samples] == ["right", "left"]       # in the bundle's order
    assert samples[0].time == samples[1].time                   # one datagram
    for sample in samples:
        np.testing.assert_array_equal(joints_to_grid(sample.joints, sample.layout),
                                      as_float32(grids[sample.hand]))
    assert receiver.wrist.latest("left") is None
    np.testing.assert_array_equal(receiver.wrist.latest("right").position, [4.0, 5.0, 6.0])


def test_a_sender_with_a_hand_names_it_and_a_bridge_keeps_the_samples(stack, rng):
    receiver = listening(stack)
    joints = rng.normal(scale=60.0, size=(21, 3))
    with OscSender(port=receiver.port, hand="left") as sender:
        sender.send_joints(joints, "mediapipe21")
        sender.send_wrist([7.0, 8.0, 9.0], [1.0, 0.0, 0.0, 0.0])
        # A sample that names its own hand goes out under that hand.
        sender.send_sample(JointsSample(1.0, joints + 1.0, "mediapipe21", hand="right"))
        assert wait_until(lambda: receiver.stats.samples == 2)
    assert receiver.latest("left").hand == "left" and receiver.wrist.latest().hand == "left"
    np.testing.assert_array_equal(receiver.latest("right").joints, as_float32(joints + 1.0))
    with pytest.raises(ValueError, match="hand: expected 'left' or 'right' or None"):
        OscSender(port=9, hand="both")
    with OscSender(port=9) as sender:
        with pytest.raises(ValueError, match="hand: expected 'left' or 'right', got 'Right'"):
            sender.send_grid(np.zeros((5, 5, 3)), hand="Right")
        with pytest.raises(ValueError, match="joints key"):
            sender.send_hands({"middle": np.zeros((5, 5, 3))}, "grid5x5")
        with pytest.raises(ValueError, match="at least one hand"):
            sender.send_hands({}, "grid5x5")
    with pytest.raises(ValueError, match="hand"):
        OscHand(port=0, hand="both")
    with pytest.raises(ValueError, match="hand"):
        receiver.latest("both")


def padded(text: bytes) -> bytes:
    return text + b"\x00" * (4 - len(text) % 4)


def datagram(address: bytes, count: int) -> bytes:
    """A hand-made OSC message (not python-osc's builder): address, type tags, big-endian
    float32 values 0, 1, 2, ..."""
    values = np.arange(count, dtype=np.float32)
    return padded(address) + padded(b"," + b"f" * count) + struct.pack(f">{count}f", *values)


@pytest.mark.parametrize("address, count, reason", [
    (b"/handsculpt/Left/joints/grid5x5", 75, "unknown hand 'Left'"),
    (b"/handsculpt/both/wrist", 7, "/handsculpt/both/wrist: unknown hand 'both'"),
    (b"/handsculpt/middle/joints/mediapipe21", 63, "unknown hand 'middle'"),
    (b"/handsculpt/left/joints/grid5x5", 74, "/handsculpt/left/joints/grid5x5: layout grid5x5 "
                                              "needs 75 values"),
    (b"/handsculpt/right/wrist", 6, "/handsculpt/right/wrist: needs 7 values"),
])
def test_bad_hand_messages_are_counted_with_their_reason(stack, address, count, reason):
    receiver = listening(stack)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.sendto(datagram(address, count), ("127.0.0.1", receiver.port))
        # Sent last on the same socket, so read after the bad one.
        raw.sendto(datagram(b"/handsculpt/left/joints/grid5x5", 75), ("127.0.0.1", receiver.port))
        assert wait_until(lambda: receiver.stats.samples == 1)
    stats = receiver.stats
    assert stats.corrupt_frames == 1 and receiver.running
    assert reason in stats.last_error
    assert receiver.hands_seen == ("left",) and receiver.wrist.latest() is None
    np.testing.assert_array_equal(receiver.latest("left").joints,
                                  np.arange(75, dtype=np.float64).reshape(25, 3))


# --- a Rig per hand from one OscHand --------------------------------------------------------------


def test_a_pair_of_rigs_sharing_one_osc_source(stack, rng):
    source = OscHand(port=0)
    pair = stack.enter_context(HandPair({"right": Rig(source), "left": Rig(source)}))
    assert pair.hands == HANDS and pair.sources == (source,)
    assert source.wait_listening(ARRIVAL)
    assert pair.latest() == {}
    grids = hand_grids(rng)
    with OscSender(port=source.port, double=True) as sender:
        sender.send_grid(grids["left"], hand="left")
        assert wait_until(lambda: source.stats.samples == 1)
        frames = pair.latest()
        assert list(frames) == ["left"] and frames["left"].hand == "left"
        sender.send_grid(grids["right"], hand="right")
        assert wait_until(lambda: source.stats.samples == 2)
    frames = pair.latest()
    assert list(frames) == ["left", "right"]
    for hand in HANDS:
        np.testing.assert_array_equal(frames[hand].grid, grids[hand])
        assert frames[hand].hand == hand
    pair.stop()
    assert not source.running


def test_a_rig_with_a_hand_takes_only_that_hand_from_a_two_hand_source(stack, rng):
    source = OscHand(port=0)
    rig = stack.enter_context(Rig(source, hand="left"))
    assert source.wait_listening(ARRIVAL) and rig.model.handedness == "left"
    grids = hand_grids(rng)
    with OscSender(port=source.port, double=True) as sender:
        sender.send_grid(grids["right"], hand="right")
        assert wait_until(lambda: source.stats.samples == 1)
        assert rig.latest() is None                 # the right hand is not this rig's
        sender.send_grid(grids["left"], hand="left")
        sender.send_grid(grids["right"] + 1.0, hand="right")
        assert wait_until(lambda: source.stats.samples == 3)
    np.testing.assert_array_equal(rig.latest().grid, grids["left"])
    # A rig without a hand takes the newest of either, as before.
    np.testing.assert_array_equal(Rig(source).latest().grid, grids["right"] + 1.0)


# --- simulated gloves, one per hand --------------------------------------------------------------


def test_simulated_gloves_say_their_hand_and_a_pair_poses_each_with_its_model(stack):
    gloves = {hand: SimulatedGlove(gesture, rate_hz=200.0, hand=hand)
              for hand, gesture in (("left", "cup"), ("right", "pinch"))}
    pair = stack.enter_context(HandPair({hand: Rig(glove) for hand, glove in gloves.items()}))
    assert wait_until(lambda: len(pair.latest()) == 2)
    for hand, frame in pair.latest().items():
        assert frame.glove.hand == hand == frame.hand
        expected = HandModel(handedness=hand).grid(gloves[hand].calibration.angles(
            frame.glove.raw))
        np.testing.assert_allclose(frame.grid, expected)
    assert pair.problems() == []
    assert SimulatedGlove().latest() is None and SimulatedGlove().hand is None
    with pytest.raises(ValueError, match="hand"):
        SimulatedGlove(hand="both")


# --- two CyberGloves and one FASTRAK with two stations, through real ptys --------------------------


def glove_raw(sensors: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(40, 220, size=sensors).astype(np.uint8)


@pytest.fixture
def studio(stack, tmp_path):
    """A left and a right emulated CyberGlove and a FASTRAK with a receiver on each wrist."""
    raws = {"left": glove_raw(22, 1), "right": glove_raw(22, 2)}
    gloves = {}
    for hand in HANDS:
        emulator = CyberGloveEmulator(22, right_handed=hand == "right",
                                      link=str(tmp_path / f"glove-{hand}"))
        emulator.set_raw(raws[hand])
        gloves[hand] = stack.enter_context(emulator)
    poses = {1: ((-20.0, 5.0, 30.0), (30.0, 10.0, -5.0)),      # cm; Euler degrees
             2: ((25.0, -4.0, 28.0), (-40.0, 5.0, 15.0))}
    tracker = stack.enter_context(FastrakEmulator(stations=2, poses=poses, rate_hz=120))
    return {"gloves": gloves, "raws": raws, "tracker": tracker, "poses": poses}


def test_two_gloves_and_two_tracker_stations_make_two_hands(stack, studio):
    tracker = Fastrak(studio["tracker"].path, stations=(1, 2))
    rigs = {hand: Rig(CyberGlove(studio["gloves"][hand].path, timeout=1.0), tracker,
                      station=station)
            for hand, station in (("left", 1), ("right", 2))}
    pair = stack.enter_context(HandPair(rigs))
    assert len(pair.sources) == 3                  # the tracker once
    assert wait_until(lambda: len(pair.latest()) == 2
                      and all(f.tracker is not None for f in pair.latest().values()),
                      timeout=5.0), [s.stats for s in pair.sources]
    frames = pair.latest()
    assert list(frames) == ["left", "right"]
    for hand, station in (("left", 1), ("right", 2)):
        frame = frames[hand]
        assert frame.hand == hand and rigs[hand].model.handedness == hand
        # The glove record is the emulated glove's, and it says which hand it fits (?R).
        np.testing.assert_array_equal(frame.glove.raw, studio["raws"][hand])
        assert frame.glove.hand == hand
        # The wrist is that hand's station, to the FASTRAK's ASCII precision (0.01 cm).
        position, euler = studio["poses"][station]
        assert frame.tracker.station == station
        np.testing.assert_allclose(frame.tracker.position, position, atol=0.005 + 1e-6)
        expected_q = rot.euler_zyx_to_quaternion(*euler)
        assert abs(abs(np.dot(frame.tracker.orientation, expected_q)) - 1.0) < 1e-6
        # The grid: that hand's model, posed by the glove's angles, placed at that station.
        expected = HandModel(handedness=hand).grid(
            Calibration.default(22).angles(studio["raws"][hand]), frame.tracker.position,
            frame.tracker.orientation, units="cm")
        np.testing.assert_allclose(frame.grid, expected, atol=1e-9)
    # Left and right differ in the ways they must: mirrored models, placed at their stations.
    assert np.linalg.norm(frames["left"].grid.mean(axis=(0, 1))
                          - frames["right"].grid.mean(axis=(0, 1))) > 300.0
    assert pair.problems() == []
    # The shared tracker was configured and started once, and is stopped once.
    emulator = studio["tracker"]
    assert emulator.commands["C"] == 1 and tracker.stats.reconnects == 0
    pair.stop()
    assert not any(source.running for source in pair.sources)
    assert wait_until(lambda: emulator.commands["c"] == 2)   # at the open, and at the close


def test_swapped_glove_ports_are_reported(stack, studio):
    rigs = {"left": Rig(CyberGlove(studio["gloves"]["right"].path, timeout=1.0)),
            "right": Rig(CyberGlove(studio["gloves"]["left"].path, timeout=1.0))}
    pair = stack.enter_context(HandPair(rigs))
    assert wait_until(lambda: len(pair.latest()) == 2, timeout=5.0)
    problems = pair.problems()
    assert len(problems) == 2
    assert problems[0].startswith("left hand: ") and problems[0].endswith("is a right glove")


def test_pairs_and_rigs_refuse_what_cannot_work(studio):
    tracker = Fastrak(studio["tracker"].path, stations=(1, 2))
    left = CyberGlove(studio["gloves"]["left"].path)
    right = CyberGlove(studio["gloves"]["right"].path)
    with pytest.raises(ValueError, match="station: 3 is not one of the tracker's stations"):
        Rig(left, tracker, station=3)
    with pytest.raises(ValueError, match="without a station each"):
        HandPair({"left": Rig(left, tracker, station=1), "right": Rig(right, tracker, station=1)})
    with pytest.raises(ValueError, match="without a station each"):
        HandPair({"left": Rig(left, tracker), "right": Rig(right, tracker, station=2)})
    with pytest.raises(ValueError, match="sends one hand"):
        HandPair({"left": Rig(left), "right": Rig(left)})
    with pytest.raises(ValueError, match="rigs key: expected 'left' or 'right'"):
        HandPair({"both": Rig(left)})
    with pytest.raises(ValueError, match="expected a Rig"):
        HandPair({})
    with pytest.raises(ValueError, match="the rig is the right hand's"):
        HandPair({"left": Rig(left, hand="right")})
    with pytest.raises(ValueError, match="its model is a right hand model"):
        HandPair({"left": Rig(left, model=HandModel())})
    with pytest.raises(ValueError, match="model: a left hand model for the right hand"):
        Rig(left, model=HandModel(handedness="left"), hand="right")
    # A one-station tracker (a bird of a Flock) reports its own station only.
    bird = FlockOfBirds(studio["tracker"].path, station=2)
    with pytest.raises(ValueError, match="station: 1, but the tracker reports station 2 only"):
        Rig(left, bird, station=1)
    assert Rig(left, bird, station=2).station == 2
    # One hand alone, as today: the right hand model unless told.
    assert Rig(left).model.handedness == "right" and Rig(left).hand is None
    assert HandPair({"left": Rig(left)}).rigs["left"].model.handedness == "left"
