"""The VMC receiver (devices.vmc) against the VMC emulator (emulate.vmc) over real UDP
sockets on loopback: the log's joints come back, forward kinematics checked against scipy, a
bundle built byte by byte, missing bones, refused messages, a busy port."""

from __future__ import annotations

import dataclasses
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pythonosc import osc_bundle_builder, osc_message_builder
from scipy.spatial.transform import Rotation

from handsculpt.devices import vmc
from handsculpt.emulate.vmc import VmcEmulator, log_joints
from handsculpt.hand import BONES_MM, FINGERTIP_TISSUE_MM
from handsculpt.logs import GloveLog, read_hands, write_hands
from handsculpt.logs.importers.leap import import_leap
from handsculpt.rotations import MAX_COORDINATE

# Seconds to wait for a datagram on loopback before calling the test failed.
ARRIVAL = 2.0
# The wire carries float32: positions near a metre keep ~6e-5 mm, and some twenty bone
# compositions add their rounding; 1e-3 mm is well above that and far below a real error.
TOLERANCE_MM = 1e-3
LEAP = Path(__file__).resolve().parents[3] / "shared" / "data" / "leap-playback"
if not LEAP.is_dir():
    LEAP = Path("/work/shared/data/leap-playback")
FRAMES = 24
TIPS = (4, 8, 12, 16, 20)
NOT_TIPS = [i for i in range(21) if i not in TIPS]
# mediapipe21: each finger's (base, middle, distal joint, tip) and our names of the fingers.
CHAINS = ((1, 2, 3, 4), (5, 6, 7, 8), (9, 10, 11, 12), (13, 14, 15, 16), (17, 18, 19, 20))
OURS = ("thumb", "index", "middle", "ring", "little")


def tip_rule(joints: np.ndarray) -> np.ndarray:
    """The tips the receiver should place for joints (n, 21, 3) whose tips give the distal
    bones' directions: DIP + (distal + tissue) / (the PIP-DIP phalanx) |PIP-DIP| along DIP->tip.
    Written from hand.BONES_MM here, not from devices.vmc."""
    tips = []
    for (_, pip, dip, tip), finger in zip(CHAINS, OURS):
        bones = BONES_MM[finger]
        ratio = (bones[3] + FINGERTIP_TISSUE_MM) / (bones[1] if finger == "thumb" else bones[2])
        segment = np.linalg.norm(joints[:, dip] - joints[:, pip], axis=-1, keepdims=True)
        direction = joints[:, tip] - joints[:, dip]
        direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
        tips.append(joints[:, dip] + ratio * segment * direction)
    return np.stack(tips, axis=1)


@pytest.fixture(scope="module")
def right_log() -> GloveLog:
    log = import_leap(LEAP / "pinch.json.lz")[0]
    assert log.hand == "right" and log.layout == "mediapipe21" and log.units == "mm"
    return dataclasses.replace(log, times=log.times[:FRAMES], joints=log.joints[:FRAMES],
                               position=None, orientation=None, has_pose=None)


@pytest.fixture(scope="module")
def two_hand_path(right_log, tmp_path_factory) -> Path:
    """A two-hand log file: the Leap right hand, and a left hand of another recording mirrored
    (x -> -x) and moved, at the same times."""
    other = import_leap(LEAP / "grab.json.lz")[0]
    left = dataclasses.replace(
        right_log, header={**right_log.header, "hand": "left",
                           "hand_model": {**right_log.header["hand_model"],
                                          "handedness": "left"}},
        joints=other.joints[:FRAMES] * [-1.0, 1.0, 1.0] + [-150.0, 20.0, 30.0])
    path = tmp_path_factory.mktemp("vmc") / "two.hslog"
    write_hands({"left": left, "right": right_log}, path)
    return path


@pytest.fixture
def receiver():
    source = vmc.VmcHand(port=0).start()
    assert source.wait_listening(ARRIVAL), source.stats.last_error
    yield source
    source.stop()


def collect(source: vmc.VmcHand, emulator: VmcEmulator,
            complete: tuple[str, ...] = ("left", "right")) -> dict[str, list]:
    """Sends every frame, each after the `complete` hands in it arrived (those with every bone),
    and returns {hand: samples}."""
    samples = []
    for frame, (_, hands) in enumerate(emulator.frames):
        before = source.stats.samples
        emulator.send(frame)
        want = sum(hand in complete for hand in hands)
        deadline = time.monotonic() + ARRIVAL
        while source.stats.samples < before + want and time.monotonic() < deadline:
            time.sleep(0.001)
        samples += source.drain()
    out: dict[str, list] = {}
    for sample in samples:
        out.setdefault(sample.hand, []).append(sample)
    return out


def test_the_two_hands_of_a_log_come_back_as_the_log_has_them(receiver, two_hand_path):
    with VmcEmulator(two_hand_path, port=receiver.port) as emulator:
        got = collect(receiver, emulator)
        expected = emulator.joints
    assert set(got) == {"left", "right"} and receiver.hands_seen == ("left", "right")
    for hand in ("left", "right"):
        joints = np.array([sample.joints for sample in got[hand]])
        assert joints.shape == (FRAMES, 21, 3)
        assert all(sample.layout == "mediapipe21" for sample in got[hand])
        np.testing.assert_allclose(joints[:, NOT_TIPS], expected[hand][:, NOT_TIPS],
                                   rtol=0, atol=TOLERANCE_MM)
        np.testing.assert_allclose(joints[:, TIPS], tip_rule(expected[hand]), rtol=0,
                                   atol=TOLERANCE_MM)
    # The emulator's joints are the file's (mm, mediapipe21: as they are).
    np.testing.assert_array_equal(expected["right"], read_hands(two_hand_path)["right"].joints)
    assert receiver.stats.corrupt_frames == 0, receiver.stats.last_error


def test_a_hand_with_missing_bones_is_not_sent_and_named(receiver, two_hand_path):
    with VmcEmulator(two_hand_path, port=receiver.port,
                     drop_bones=("LeftRingDistal", "LeftThumbProximal")) as emulator:
        got = collect(receiver, emulator, complete=("right",))
    assert set(got) == {"right"} and len(got["right"]) == FRAMES
    assert receiver.hands_seen == ("right",) and receiver.latest("left") is None
    assert receiver.missing("left") == ("LeftThumbProximal", "LeftRingDistal")
    assert receiver.missing("right") == ()
    line = receiver.status_line()
    assert "left: missing LeftThumbProximal, LeftRingDistal" in line and "right:" not in line


def test_the_emulator_plays_a_log_file_at_its_timestamps_from_the_command_line(receiver,
                                                                                 two_hand_path):
    span = float(np.ptp(read_hands(two_hand_path)["right"].times))
    command = [sys.executable, "-m", "handsculpt.emulate", "vmc", "--log",
               str(two_hand_path), "--port", str(receiver.port), "--speed", str(span / 0.2)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "left+right" in done.stdout
    deadline = time.monotonic() + ARRIVAL
    while receiver.stats.samples < 2 * FRAMES and time.monotonic() < deadline:
        time.sleep(0.005)
    samples = receiver.drain()
    assert [s.hand for s in samples].count("right") == FRAMES
    assert [s.hand for s in samples].count("left") == FRAMES


# --- forward kinematics against an independent oracle ---------------------------------------------

def random_skeleton(rng: np.random.Generator, upper_chest: bool):
    """Random local poses (float32, as on the wire) of every bone of both hands and the root:
    {name: (position (3,), quaternion x y z w)}."""
    names = ["root"] + list(vmc.arm_chain("left", upper_chest))
    names += [n for n in vmc.hand_bones("left") + vmc.hand_bones("right") if n not in names]
    if upper_chest:
        names += ["UpperChest"] if "UpperChest" not in names else []
    poses = {}
    for name in names:
        position = rng.normal(scale=0.1, size=3).astype(np.float32)
        quat = (Rotation.random(random_state=rng).as_quat() * rng.uniform(0.5, 2.0))
        poses[name] = (position, quat.astype(np.float32))
    return poses


def oracle(poses, hand: str, upper_chest: bool) -> np.ndarray:
    """scipy's composition of the skeleton: (21, 3) mediapipe21 in mm, tips by the rule."""
    side = "Left" if hand == "left" else "Right"
    chain = ["Hips", "Spine", "Chest"] + (["UpperChest"] if upper_chest else [])
    chain += [side + b for b in ("Shoulder", "UpperArm", "LowerArm", "Hand")]
    rot = Rotation.from_quat(poses["root"][1].astype(np.float64))
    pos = poses["root"][0].astype(np.float64)
    for name in chain:
        p, q = (v.astype(np.float64) for v in poses[name])
        rot, pos = rot * Rotation.from_quat(q), pos + rot.apply(p)
    points = [pos]
    for finger, ours in zip(("Thumb", "Index", "Middle", "Ring", "Little"), OURS):
        r, x = rot, pos
        for phalanx in ("Proximal", "Intermediate", "Distal"):
            p, q = (v.astype(np.float64) for v in poses[side + finger + phalanx])
            r, x = r * Rotation.from_quat(q), x + r.apply(p)
            points.append(x)
        bones = BONES_MM[ours]
        ratio = (bones[3] + FINGERTIP_TISSUE_MM) / (bones[1] if ours == "thumb" else bones[2])
        points.append(x + ratio * r.apply(p))
    return np.array(points) * [1000.0, 1000.0, -1000.0]


def skeleton_bundle(poses) -> bytes:
    bundle = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
    for name, (p, q) in poses.items():
        address = vmc.ADDRESS_ROOT if name == "root" else vmc.ADDRESS_BONE
        builder = osc_message_builder.OscMessageBuilder(address=address)
        builder.add_arg(name, "s")
        for value in (*p, *q):
            builder.add_arg(float(value), "f")
        bundle.add_content(builder.build())
    return bundle.build().dgram


@pytest.mark.parametrize("upper_chest", [True, False])
def test_forward_kinematics_agree_with_scipy(receiver, upper_chest):
    rng = np.random.default_rng(7 + upper_chest)
    poses = random_skeleton(rng, upper_chest)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
        out.sendto(skeleton_bundle(poses), ("127.0.0.1", receiver.port))
        assert receiver.wait_for_sample(ARRIVAL, after=0) is not None
        deadline = time.monotonic() + ARRIVAL
        while len(receiver.hands_seen) < 2 and time.monotonic() < deadline:
            time.sleep(0.001)
    for hand in ("left", "right"):
        got = receiver.latest(hand).joints
        # Positions of up to a metre or so, from float32 inputs composed in float64.
        np.testing.assert_allclose(got, oracle(poses, hand, upper_chest), rtol=0, atol=1e-6)
    grid = receiver.latest_grid("left")
    assert grid.shape == (5, 5, 3)


# --- a bundle built byte by byte ------------------------------------------------------------------

def osc_string(text: str) -> bytes:
    raw = text.encode() + b"\0"
    return raw + b"\0" * (-len(raw) % 4)


def bone_message(address: str, name: str, values, tags: str = "fffffff") -> bytes:
    return (osc_string(address) + osc_string("," + "s" + tags) + osc_string(name)
            + struct.pack(">" + "f" * len(values), *values))


def hand_bundle(messages: list[bytes]) -> bytes:
    body = b"".join(struct.pack(">i", len(m)) + m for m in messages)
    return b"#bundle\0" + struct.pack(">II", 0, 1) + body


def right_hand_by_hand(skip: str | None = None) -> tuple[list[bytes], np.ndarray]:
    """A right-hand skeleton as VMC bytes (identity turns but the Hand, turned 90 degrees about
    Unity's y) and its joints worked out by hand in our mm."""
    root = bone_message(vmc.ADDRESS_ROOT, "root", (0.5, 0, 0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0),
                        tags="f" * 13)
    chain = [("Hips", (0, 1, 0)), ("Spine", (0, 0.1, 0)), ("Chest", (0, 0.1, 0)),
             ("RightShoulder", (0.1, 0.1, 0)), ("RightUpperArm", (0.1, 0, 0)),
             ("RightLowerArm", (0.2, 0, 0)), ("RightHand", (0.2, 0, 0.1))]
    s = np.sqrt(0.5)
    messages = [root]
    for name, p in chain:
        quat = (0, s, 0, s) if name == "RightHand" else (0, 0, 0, 1)
        messages.append(bone_message(vmc.ADDRESS_BONE, name, (*p, *quat)))
    # Wrist: the root's 0.5 plus the chain's offsets: (1.1, 1.3, 0.1) m -> (1100, 1300, -100).
    wrist = np.array([1100.0, 1300.0, -100.0])
    # Under the Hand's turn (Ry 90: Unity x -> -z), a finger bone's (0.02, 0, 0) goes to
    # Unity (0, 0, -0.02), ours (0, 0, +20 mm); its (0, 0.01, 0) stays (0, 10, 0) mm.
    joints = [wrist]
    for k, finger in enumerate(("Thumb", "Index", "Middle", "Ring", "Little")):
        joint = wrist + [0.0, 10.0 * k, 0.0]
        for phalanx in ("Proximal", "Intermediate", "Distal"):
            offset = (0.0, 0.01 * k, 0.0) if phalanx == "Proximal" else (0.02, 0.0, 0.0)
            name = "Right" + finger + phalanx
            if name != skip:
                messages.append(bone_message(vmc.ADDRESS_BONE, name, (*offset, 0, 0, 0, 1)))
            if phalanx != "Proximal":
                joint = joint + [0.0, 0.0, 20.0]
            joints.append(joint)
        ours = OURS[k]
        ratio = (BONES_MM[ours][3] + FINGERTIP_TISSUE_MM) / BONES_MM[ours][
            1 if ours == "thumb" else 2]
        joints.append(joint + [0.0, 0.0, 20.0 * ratio])
    return messages, np.array(joints)


def send(port: int, *datagrams: bytes) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
        for datagram in datagrams:
            out.sendto(datagram, ("127.0.0.1", port))


def test_a_bundle_built_byte_by_byte_is_read_right(receiver):
    messages, expected = right_hand_by_hand()
    extra = [osc_string("/VMC/Ext/Blend/Val") + osc_string(",sf") + osc_string("A")
             + struct.pack(">f", 0.5), osc_string(vmc.ADDRESS_OK) + osc_string(",i")
             + struct.pack(">i", 1)]
    send(receiver.port, hand_bundle(extra + messages))
    sample = receiver.wait_for_sample(ARRIVAL, after=0)
    assert sample is not None and sample.hand == "right", receiver.stats.last_error
    np.testing.assert_allclose(sample.joints, expected, rtol=0, atol=1e-4)
    assert receiver.stats.corrupt_frames == 0
    assert receiver.hands_seen == ("right",)


def test_bare_messages_wait_for_the_end_of_the_frame(receiver):
    messages, expected = right_hand_by_hand()
    end = osc_string(vmc.ADDRESS_TIME) + osc_string(",f") + struct.pack(">f", 1)
    for frames in (1, 2):                       # the second frame: every bone known already
        send(receiver.port, *messages, end)     # each message its own datagram, as some send
        sample = receiver.wait_for_sample(ARRIVAL, after=frames - 1)
        assert sample is not None
        np.testing.assert_allclose(sample.joints, expected, rtol=0, atol=1e-4)
    # A bundle after them, its hips a metre higher: once its sample is in, every datagram
    # before it was read.
    higher = bone_message(vmc.ADDRESS_BONE, "Hips", (0, 2, 0, 0, 0, 0, 1))
    send(receiver.port, hand_bundle(messages + [higher]))
    deadline = time.monotonic() + ARRIVAL
    while receiver.latest("right").joints[0, 1] < expected[0, 1] + 500.0 \
            and time.monotonic() < deadline:
        time.sleep(0.001)
    np.testing.assert_allclose(receiver.latest("right").joints, expected + [0.0, 1000.0, 0.0],
                               rtol=0, atol=1e-3)
    assert receiver.stats.samples == 3           # one per frame, not one per bone


# --- refused input --------------------------------------------------------------------------------

BAD = {
    "garbage": b"\x00\x01garbage!",
    "element past the end": b"#bundle\0" + struct.pack(">IIi", 0, 1, 400) + b"/x\0\0",
    "NaN position": bone_message(vmc.ADDRESS_BONE, "RightHand", (np.nan, 0, 0, 0, 0, 0, 1)),
    "infinite quaternion": bone_message(vmc.ADDRESS_BONE, "Hips", (0, 0, 0, np.inf, 0, 0, 1)),
    "beyond the limit": bone_message(vmc.ADDRESS_BONE, "Spine",
                                     (2 * MAX_COORDINATE, 0, 0, 0, 0, 0, 1)),
    "zero quaternion": bone_message(vmc.ADDRESS_BONE, "RightIndexDistal", (0, 0, 0, 0, 0, 0, 0)),
    "too few values": bone_message(vmc.ADDRESS_BONE, "RightHand", (0, 0, 0, 0, 0, 1),
                                   tags="ffffff"),
    "too many values": bone_message(vmc.ADDRESS_BONE, "RightHand", (0, 0, 0, 0, 0, 0, 1, 1),
                                    tags="ffffffff"),
    "no name": osc_string(vmc.ADDRESS_BONE) + osc_string(",ifffffff")
    + struct.pack(">i7f", 3, 0, 0, 0, 0, 0, 0, 1),
    "root too short": bone_message(vmc.ADDRESS_ROOT, "root", (0, 0, 0, 0, 0, 1), tags="ffffff"),
    "cut off": bone_message(vmc.ADDRESS_BONE, "RightHand", (0, 0, 0, 0, 0, 0, 1))[:-2],
}
# Not errors: what VMC senders send besides bones, and bones no hand uses.
IGNORED = {
    "blend shape": osc_string("/VMC/Ext/Blend/Val") + osc_string(",sf") + osc_string("Joy")
    + struct.pack(">f", 1.0),
    "apply": osc_string("/VMC/Ext/Blend/Apply"),
    "unused bone, zero quaternion": bone_message(vmc.ADDRESS_BONE, "LeftUpperLeg",
                                                 (0, 0, 0, 0, 0, 0, 0)),
    "root with MR extras": bone_message(vmc.ADDRESS_ROOT, "root", (0,) * 6 + (1,) + (1,) * 6,
                                        tags="f" * 13),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_message_is_counted_not_raised(receiver, case):
    send(receiver.port, BAD[case], *IGNORED.values())
    messages, expected = right_hand_by_hand()
    send(receiver.port, hand_bundle(messages))     # then a good frame: still read
    sample = receiver.wait_for_sample(ARRIVAL, after=0)
    assert sample is not None
    np.testing.assert_allclose(sample.joints, expected, rtol=0, atol=1e-4)
    stats = receiver.stats
    assert stats.corrupt_frames == 1, (case, stats.last_error)
    assert stats.last_error and receiver.running


def test_what_vmc_senders_send_besides_bones_is_not_an_error(receiver):
    send(receiver.port, *IGNORED.values())
    messages, _ = right_hand_by_hand()
    send(receiver.port, hand_bundle(messages))
    assert receiver.wait_for_sample(ARRIVAL, after=0) is not None
    assert receiver.stats.corrupt_frames == 0, receiver.stats.last_error


def test_a_hand_flung_beyond_the_limit_is_counted(receiver):
    messages, _ = right_hand_by_hand()
    # Every offset within the limit, their sum beyond it once in mm.
    far = [bone_message(vmc.ADDRESS_BONE, name, (0.9 * MAX_COORDINATE, 0, 0, 0, 0, 0, 1))
           for name in ("Hips", "Spine", "Chest")]
    send(receiver.port, hand_bundle(messages[:1] + far + messages[4:]))
    deadline = time.monotonic() + ARRIVAL
    while receiver.stats.corrupt_frames == 0 and time.monotonic() < deadline:
        time.sleep(0.001)
    assert receiver.stats.corrupt_frames == 1 and "beyond" in receiver.stats.last_error
    assert receiver.latest("right") is None


def test_a_missing_bone_of_a_hand_built_by_hand_is_named(receiver):
    messages, _ = right_hand_by_hand(skip="RightMiddleIntermediate")
    send(receiver.port, hand_bundle(messages))
    deadline = time.monotonic() + ARRIVAL
    while "missing" not in receiver.status_line() and time.monotonic() < deadline:
        time.sleep(0.001)
    assert "right: missing RightMiddleIntermediate" in receiver.status_line()
    assert receiver.stats.samples == 0


def test_silence_is_reported(receiver):
    assert "no frames" not in receiver.status_line(now=time.monotonic())
    assert "no frames for 5 s" in receiver.status_line(now=time.monotonic() + 5.0)


def test_a_busy_port_is_an_error_naming_it():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        source = vmc.VmcHand(port=port, reconnect=False).start()
        try:
            assert not source.wait_listening(0.3)
            deadline = time.monotonic() + ARRIVAL
            while source.stats.last_error is None and time.monotonic() < deadline:
                time.sleep(0.001)
            assert f"UDP port {port} on 127.0.0.1 is in use" in source.stats.last_error
        finally:
            source.stop()


def test_a_glove_log_gives_the_hand_models_joints():
    from handsculpt.hand import Calibration, HandModel

    rng = np.random.default_rng(3)
    raw = rng.integers(40, 220, size=(5, 22), dtype=np.uint8)
    log = GloveLog(header={"kind": "glove", "sensors": 22, "units": "cm", "hand": "left"},
                   times=np.arange(5) * 0.01, raw=raw)
    joints = log_joints(log)
    grid = HandModel(handedness="left").grid(Calibration.default(22).angles(raw))
    np.testing.assert_allclose(joints[:, 0], 0.0, atol=1e-9)            # the wrist
    np.testing.assert_allclose(joints[:, 1:].reshape(5, 5, 4, 3), grid[:, :, 1:], atol=1e-12)


def test_mangled_bundles_never_raise_and_never_give_a_hand_out_of_range(two_hand_path):
    """Random byte flips, cuts and huge floats in real emulator bundles, fed to the decoder."""
    source = vmc.VmcHand(port=0)            # never started: the decoder alone
    with VmcEmulator(two_hand_path, port=9) as emulator:
        seeds = [emulator.datagram(k) for k in range(3)]
    rng = np.random.default_rng(11)
    for k in range(600):
        dgram = bytearray(seeds[k % len(seeds)])
        for _ in range(rng.integers(1, 4)):
            spot = int(rng.integers(len(dgram)))
            dgram[spot:spot + 4] = rng.choice([b"\x7f\x80\x00\x00", b"\x7f\x7f\xff\xff",
                                               bytes(rng.integers(0, 256, 4, dtype=np.uint8))])
        if k % 5 == 0:
            dgram = dgram[:int(rng.integers(len(dgram)))]
        for sample in source._parse_datagram(bytes(dgram), now=float(k)):
            assert sample.joints.shape == (21, 3)
            assert np.all(np.abs(sample.joints) <= MAX_COORDINATE)
    assert source.stats.corrupt_frames > 0
