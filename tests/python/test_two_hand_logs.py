"""Two-hand logs on real files: HSLOG version 3 written and read back bit for bit, the lines'
interleaving, every malformed line named by file, line and field, the hand ids of one-hand logs,
HandsReplay from one two-hand log against two one-hand logs of the same data, recording a
two-hand source, and old logs read as before."""

from __future__ import annotations

import dataclasses
import gzip
import json
import re

import numpy as np
import pytest

from handsculpt.devices.base import GloveSample, JointsSample, TrackerSample
from handsculpt.hand import Calibration, HandModel, gesture_angles
from handsculpt.logs import (
    HANDS,
    MAGIC,
    GloveLog,
    HandsReplay,
    LogFormatError,
    LogWriter,
    Recorder,
    Replay,
    read_hands,
    read_log,
    write_hands,
    write_log,
)
from handsculpt.logs.format import log_hand

SENSORS = 22


def header_of(path) -> dict:
    first = path.read_text().split("\n", 1)[0]
    return json.loads(first[len(MAGIC) + 1:])


def sample_lines(path) -> list[str]:
    return [line for line in path.read_text().split("\n")[1:] if line]


def glove_data(rng, n: int, t0: float, step: float):
    """n glove samples with awkward floats: times t0 + k * step plus jitter, every third sample
    without a pose."""
    times = t0 + np.arange(n) * step + rng.uniform(0, step / 3, n)
    raw = rng.integers(0, 256, size=(n, SENSORS), dtype=np.uint8)
    position = rng.normal(scale=30.0, size=(n, 3))
    orientation = rng.normal(size=(n, 4))
    orientation /= np.linalg.norm(orientation, axis=1, keepdims=True)
    return times, raw, position, orientation, np.arange(n) % 3 != 0


def calibration(offset: float) -> dict:
    return Calibration(np.full(SENSORS, 0.6), np.full(SENSORS, offset)).to_dict()


def write_one_hand(path, hand: str, data, **options) -> None:
    times, raw, position, orientation, has_pose = data
    with LogWriter(path, sensors=SENSORS, hand=hand, rate_hz=100.0,
                   hand_model={"handedness": hand}, **options) as writer:
        for i in range(len(times)):
            pose = (position[i], orientation[i]) if has_pose[i] else (None, None)
            writer.write(times[i], raw[i], *pose)


@pytest.fixture
def two_gloves(tmp_path, rng):
    """A left and a right glove log (different clocks, calibrations and hand models) and their
    data."""
    data = {"left": glove_data(rng, 40, 10.0, 0.01), "right": glove_data(rng, 55, 10.004, 0.008)}
    paths = {hand: tmp_path / f"{hand}.hslog" for hand in HANDS}
    for k, hand in enumerate(HANDS):
        write_one_hand(paths[hand], hand, data[hand], calibration=calibration(10.0 + k),
                       device=f"CyberGlove {hand}")
    return paths, data


def same_log(a: GloveLog, b: GloveLog) -> None:
    """Bit-for-bit equal samples."""
    assert a.kind == b.kind and a.hand == b.hand
    for name in ("times", "raw", "joints", "angles", "has_pose", "position", "orientation"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert x.dtype == y.dtype and x.shape == y.shape, name
            assert x.tobytes() == y.tobytes(), name


# --- the hand of a one-hand log -------------------------------------------------------------------


@pytest.mark.parametrize("header, hand", [
    ({}, "right"),
    ({"hand_model": {}}, "right"),
    ({"hand_model": {"handedness": "left"}}, "left"),
    ({"hand": "left"}, "left"),
    ({"hand": "right", "hand_model": {"handedness": "right"}}, "right"),
])
def test_one_rule_decides_the_hand_of_a_one_hand_log(header, hand):
    assert log_hand(header) == hand


def test_the_writer_names_the_hand_it_is_given(tmp_path):
    with LogWriter(tmp_path / "l.hslog", sensors=18, hand="left") as w:
        w.write(0.0, np.zeros(18))
    header = header_of(tmp_path / "l.hslog")
    assert header["hand"] == "left" and header["version"] == 1
    assert read_log(tmp_path / "l.hslog").hand == "left"
    # Its replay takes a left hand model though the header's hand model names none.
    assert Replay(tmp_path / "l.hslog").hand()[0].handedness == "left"
    # Without hand= the header is what it always was: no "hand", read as right.
    with LogWriter(tmp_path / "r.hslog", sensors=4) as w:
        w.write(0.0, [1, 2, 3, 4])
    assert "hand" not in header_of(tmp_path / "r.hslog")
    assert read_hands(tmp_path / "r.hslog").keys() == {"right"}


def test_the_writer_refuses_a_hand_its_hand_model_contradicts(tmp_path):
    with pytest.raises(ValueError, match="hand.*handedness is 'right'"):
        LogWriter(tmp_path / "a.hslog", hand="left", hand_model={"handedness": "right"})
    with pytest.raises(ValueError, match="hands: unknown hand 'middle'"):
        LogWriter(tmp_path / "b.hslog", hand="middle")
    with pytest.raises(ValueError, match="not both"):
        LogWriter(tmp_path / "c.hslog", hand="left", hands=HANDS)
    with pytest.raises(ValueError, match="hand_headers.left: kind is a field both hands share"):
        LogWriter(tmp_path / "d.hslog", hands=HANDS, hand_headers={"left": {"kind": "joints"}})
    with pytest.raises(ValueError, match="hand_headers.left: the left hand's hand_model"):
        LogWriter(tmp_path / "e.hslog", hands=HANDS, hand_model={"handedness": "right"})
    assert not any((tmp_path / name).exists() for name in "abcde")


@pytest.mark.parametrize("extra, reason", [
    ({"hand": "middle"}, "header: hand: expected 'left' or 'right', got 'middle'"),
    ({"hand": "left", "hand_model": {"handedness": "right"}},
     "header: hand: 'left' but hand_model.handedness is 'right'"),
])
def test_a_one_hand_header_with_a_bad_hand_is_refused(tmp_path, extra, reason):
    path = tmp_path / "bad.hslog"
    header = {"format": "HSLOG", "version": 1, "kind": "glove", "sensors": 1, **extra}
    path.write_text(f"{MAGIC} {json.dumps(header)}\n0.0 00\n")
    with pytest.raises(LogFormatError, match=f"bad.hslog, line 1: {re.escape(reason)}"):
        read_log(path)


# --- writing and reading two hands ----------------------------------------------------------------


def test_write_hands_round_trips_both_hands_bit_for_bit(tmp_path, two_gloves):
    paths, _ = two_gloves
    logs = {hand: read_log(paths[hand]) for hand in HANDS}
    both = tmp_path / "both.hslog"
    write_hands(logs, both)
    header = header_of(both)
    assert header["version"] == 3 and header["hands"] == ["left", "right"]
    assert "hand" not in header and header["kind"] == "glove" and header["sensors"] == SENSORS
    # What the hands share is written once, what differs per hand.
    assert header["rate_hz"] == 100.0
    assert set(header["hand_headers"]["left"]) == {"calibration", "device", "hand_model"}
    back = read_hands(both)
    assert list(back) == ["left", "right"]
    for hand in HANDS:
        same_log(back[hand], logs[hand])
        expected = {k: v for k, v in logs[hand].header.items() if k not in ("version", "created")}
        got = {k: v for k, v in back[hand].header.items() if k not in ("version", "created")}
        assert got == expected
        same_log(read_log(both, hand=hand), logs[hand])
    # And again: the same bytes but the time the file was made.
    again = tmp_path / "again.hslog.gz"
    write_hands(back, again)
    made = header_of(both)["created"]
    text = read_hands(again)["left"].header["created"]
    assert gzip.decompress(again.read_bytes()).decode() == both.read_text().replace(made, text)


def test_lines_interleave_in_time_order(tmp_path, two_gloves):
    paths, data = two_gloves
    both = tmp_path / "both.hslog"
    write_hands({hand: read_log(paths[hand]) for hand in HANDS}, both)
    lines = sample_lines(both)
    assert len(lines) == len(data["left"][0]) + len(data["right"][0])
    tags = [line.split()[0] for line in lines]
    times = [float(line.split()[1]) for line in lines]
    assert times == sorted(times)
    merged = sorted([(t, 0) for t in data["left"][0]] + [(t, 1) for t in data["right"][0]])
    assert tags == [HANDS[k] for _, k in merged]


def test_ties_put_the_left_hand_first_and_a_live_order_is_kept(tmp_path):
    """write_hands puts the left hand's line first at equal times; LogWriter keeps the order it
    is called in, where a hand's line may be earlier than the other hand's line before it."""
    path = tmp_path / "live.hslog"
    with LogWriter(path, kind="angles", hands=HANDS) as w:
        w.write_angles(1.0, gesture_angles("fist"), hand="right")
        w.write_angles(0.99, gesture_angles("flat"), hand="left")
        w.write_angles(1.0, gesture_angles("cup"), hand="left")
    assert [line.split()[:2] for line in sample_lines(path)] == [
        ["right", "1.0"], ["left", "0.99"], ["left", "1.0"]]
    logs = read_hands(path)
    np.testing.assert_array_equal(logs["left"].times, [0.99, 1.0])
    np.testing.assert_array_equal(logs["right"].angles, [gesture_angles("fist")])
    again = tmp_path / "merged.hslog"
    write_hands(logs, again)
    assert [line.split()[:2] for line in sample_lines(again)] == [
        ["left", "0.99"], ["left", "1.0"], ["right", "1.0"]]


@pytest.mark.parametrize("kind", ["glove", "joints", "angles", "tracker"])
def test_every_kind_has_two_hands(tmp_path, rng, kind):
    path = tmp_path / f"{kind}.hslog.gz"
    options = {"glove": {"sensors": 3}, "joints": {"layout": "grid5x5"}}.get(kind, {})
    quat = np.array([0.5, 0.5, 0.5, 0.5])
    written = {hand: [] for hand in HANDS}
    with LogWriter(path, kind=kind, hands=HANDS,
                   hand_headers={"left": {"station": 1}, "right": {"station": 2}}
                   if kind == "tracker" else None, **options) as w:
        for k in range(6):
            hand = HANDS[k % 2]
            value = {"glove": rng.integers(0, 256, 3), "joints": rng.normal(size=(25, 3)),
                     "angles": rng.uniform(-90, 90, 22)}.get(kind)
            position = rng.normal(size=3)
            if kind == "tracker":
                w.write_pose(0.1 * k, position, quat, hand=hand)
            else:
                getattr(w, {"glove": "write", "joints": "write_joints",
                            "angles": "write_angles"}[kind])(0.1 * k, value, position, quat,
                                                             hand=hand)
            written[hand].append((0.1 * k, value, position))
    logs = read_hands(path)
    for hand in HANDS:
        log = logs[hand]
        assert log.kind == kind and log.hand == hand and len(log) == 3
        np.testing.assert_array_equal(log.times, [t for t, _, _ in written[hand]])
        np.testing.assert_array_equal(log.position, [p for _, _, p in written[hand]])
        if kind != "tracker":
            data = {"glove": log.raw, "joints": log.joints, "angles": log.angles}[kind]
            np.testing.assert_array_equal(data, [v for _, v, _ in written[hand]])
    if kind == "tracker":
        assert logs["left"].header["station"] == 1 and logs["right"].header["station"] == 2
    again = tmp_path / f"again-{kind}.hslog"
    write_hands(logs, again)
    for hand, log in read_hands(again).items():
        same_log(log, logs[hand])
        assert log.header.get("station") == logs[hand].header.get("station")


def test_write_hands_of_one_hand_writes_a_one_hand_log(tmp_path, two_gloves):
    paths, _ = two_gloves
    # A log whose header names no hand is taken as the hand it is given as.
    log = read_log(paths["right"])
    plain = dataclasses.replace(log, header={k: v for k, v in log.header.items()
                                             if k not in ("hand", "hand_model")})
    write_hands({"left": plain}, tmp_path / "one.hslog")
    header = header_of(tmp_path / "one.hslog")
    assert header["version"] == 1 and header["hand"] == "left"
    same_log(read_log(tmp_path / "one.hslog"), dataclasses.replace(
        log, header={**log.header, "hand": "left", "hand_model": {}}))
    with pytest.raises(ValueError, match="given as the left hand, but its header says it is the "
                                         "right hand"):
        write_hands({"left": log}, tmp_path / "wrong.hslog")


def test_write_hands_refuses_hands_that_cannot_share_a_file(tmp_path, two_gloves, rng):
    paths, _ = two_gloves
    left = read_log(paths["left"])
    other = tmp_path / "other.hslog"
    with LogWriter(other, sensors=18, hand="right") as w:
        w.write(0.0, np.zeros(18))
    with pytest.raises(ValueError, match="sensors: the left log has 22, the right 18"):
        write_hands({"left": left, "right": read_log(other)}, tmp_path / "x.hslog")
    with LogWriter(other, sensors=22, hand="right", units="in", overwrite=True) as w:
        w.write(0.0, np.zeros(22))
    with pytest.raises(ValueError, match="units: the left log has 'cm', the right 'in'"):
        write_hands({"left": left, "right": read_log(other)}, tmp_path / "x.hslog")
    assert not (tmp_path / "x.hslog").exists()


# --- errors, named --------------------------------------------------------------------------------


def two_hand_file(path, lines: str, **header) -> None:
    head = {"format": "HSLOG", "version": 3, "kind": "glove", "sensors": 2,
            "hands": ["left", "right"], **header}
    path.write_text(f"{MAGIC} {json.dumps(head)}\n{lines}")


@pytest.mark.parametrize("lines, line, reason", [
    ("left 0.0 0102\nmiddle 0.1 0304\n", 3,
     "hand: expected 'left' or 'right' (the header's hands), got 'middle'"),
    ("left 0.0 0102\n0.1 0304\n", 3, "expected 3 fields (hand, time, sensor hex) or 10"),
    ("left 0.5 0102\nright 0.1 0304\nleft 0.4 0506\n", 4,
     "time: 0.4 is before the previous left sample's 0.5"),
    ("left 0.0 0102\nright 0.1 03x4\n", 3, "sensors: not hexadecimal: '03x4'"),
    ("right 0.0 0102\nright nan 0304\n", 3, "time: expected a finite number, got 'nan'"),
])
def test_a_malformed_two_hand_line_is_named(tmp_path, lines, line, reason):
    path = tmp_path / "two.hslog"
    two_hand_file(path, lines)
    with pytest.raises(LogFormatError, match=f"two.hslog, line {line}: {re.escape(reason)}"):
        read_hands(path)
    # on_error="skip" keeps the other lines and says which it skipped.
    logs = read_hands(path, on_error="skip")
    assert logs["left"].skipped == 1 and logs["left"].skipped_lines[0][0] == line
    assert sum(len(log) for log in logs.values()) == lines.count("\n") - 1


def test_a_hand_not_in_the_header_is_a_malformed_line(tmp_path):
    path = tmp_path / "left-only.hslog"
    two_hand_file(path, "left 0.0 0102\nright 0.1 0304\n", hands=["left"])
    with pytest.raises(LogFormatError, match="line 3: hand: expected 'left' \\(the header's "
                                             "hands\\), got 'right'"):
        read_hands(path)


def test_read_log_of_a_two_hand_log_needs_the_hand(tmp_path):
    path = tmp_path / "two.hslog"
    two_hand_file(path, "left 0.0 0102\nright 0.1 0304\n")
    with pytest.raises(LogFormatError, match="two.hslog: a two-hand log \\(hands left, right\\): "
                                             "pass hand='left' or hand='right' to read_log, or "
                                             "read both with read_hands"):
        read_log(path)
    assert read_log(path, hand="right").raw.tolist() == [[3, 4]]
    one = tmp_path / "left-only.hslog"
    two_hand_file(one, "left 0.0 0102\n", hands=["left"])
    with pytest.raises(LogFormatError, match="asked for the 'right' hand; the log holds left"):
        read_log(one, hand="right")
    with pytest.raises(LogFormatError, match="asked for the left hand; the log is of the right"):
        with LogWriter(tmp_path / "r.hslog", sensors=2) as w:
            w.write(0.0, [1, 2])
        read_log(tmp_path / "r.hslog", hand="left")


@pytest.mark.parametrize("header, reason", [
    ({"hands": ["right", "left"]}, "hands: expected a list of 'left' and/or 'right' in that "
                                   "order, each once, got ['right', 'left']"),
    ({"hands": ["left", "left"]}, "hands: expected a list"),
    ({"hands": "left"}, "hands: expected a list"),
    ({"hands": None}, "hands: expected a list"),
    ({"hand": "left"}, "hand: a two-hand log (version 3) names its hands in 'hands'"),
    ({"hand_headers": {"middle": {}}}, "hand_headers: expected an object keyed by the hands"),
    ({"hand_headers": {"left": []}}, "hand_headers.left: expected a JSON object"),
    ({"hand_headers": {"left": {"sensors": 3}}}, "hand_headers.left: sensors: a field both hands "
                                                 "share"),
    ({"hand_headers": {"left": {"hand_model": []}}},
     "hand left: hand_model: expected a JSON object"),
    ({"hand_headers": {"right": {"hand_model": {"handedness": "left"}}}},
     "hand right: hand: 'right' but hand_model.handedness is 'left'"),
    ({"hand_model": {"handedness": "right"}}, "hand left: hand: 'left' but hand_model"),
])
def test_a_bad_two_hand_header_is_named(tmp_path, header, reason):
    path = tmp_path / "two.hslog"
    two_hand_file(path, "left 0.0 0102\n", **header)
    with pytest.raises(LogFormatError, match=f"two.hslog, line 1: header: {re.escape(reason)}"):
        read_hands(path)


def test_a_cut_off_two_hand_log_warns_and_keeps_both_hands(tmp_path, two_gloves):
    paths, _ = two_gloves
    both = tmp_path / "both.hslog"
    write_hands({hand: read_log(paths[hand]) for hand in HANDS}, both)
    both.write_bytes(both.read_bytes()[:-5])
    with pytest.warns(UserWarning, match="truncated") as caught:
        logs = read_hands(both)
    assert caught[0].filename == __file__
    assert logs["left"].truncated and logs["right"].truncated
    assert len(logs["left"]) + len(logs["right"]) == 94


# --- replay ---------------------------------------------------------------------------------------


def test_hands_replay_of_one_two_hand_log_equals_that_of_its_two_one_hand_logs(tmp_path,
                                                                            two_gloves):
    paths, _ = two_gloves
    both = tmp_path / "both.hslog.gz"
    write_hands({hand: read_log(paths[hand]) for hand in HANDS}, both)
    one = HandsReplay(both)
    two = HandsReplay([paths["right"], paths["left"]])
    mapped = HandsReplay({"left": paths["left"], "right": read_log(paths["right"])})
    times = np.linspace(9.9, 10.6, 57)            # before both hands, across, after the left's end
    for replay in (two, mapped):
        assert replay.hands == one.hands == HANDS
        assert (replay.start, replay.end) == (one.start, one.end)
        a, b = one.grids_at(times), replay.grids_at(times)
        for hand in HANDS:
            assert a[hand].tobytes() == b[hand].tobytes()
    # Each hand is its own Replay: its own calibration and hand model, its own clamping.
    for hand in HANDS:
        alone = Replay(paths[hand])
        assert one.grids_at(times)[hand].tobytes() == alone.grids_at(times).tobytes()
        model, cal = one.hand_model(hand)
        assert model.handedness == hand and cal.offset[0] == (10.0 if hand == "left" else 11.0)
    assert one.start == min(Replay(p).start for p in paths.values())
    assert one.end == max(Replay(p).end for p in paths.values())
    grids = list(one.grids(50.0))
    assert len(grids) == int(np.floor((one.end - one.start) * 50.0 + 1e-9)) + 1
    assert grids[3][1]["left"].tobytes() == one.grids_at([grids[3][0]])["left"][0].tobytes()
    models = {"left": HandModel(handedness="left", size=1.2)}
    bigger = one.grids_at([10.2], models=models)["left"]
    np.testing.assert_allclose(bigger, Replay(paths["left"]).grids_at([10.2],
                                                                      model=models["left"]))


def test_hands_replay_refuses_two_logs_of_one_hand_naming_both(tmp_path, two_gloves):
    paths, _ = two_gloves
    with pytest.raises(ValueError, match=f"{re.escape(str(paths['left']))} and "
                                         f"{re.escape(str(paths['left']))} are both left-hand"):
        HandsReplay([paths["left"], paths["left"]])
    with pytest.raises(ValueError, match="given as the right hand, but its header says it is "
                                         "the left hand"):
        HandsReplay({"right": paths["left"]})
    with pytest.raises(ValueError, match="hand: expected one of"):
        HandsReplay(paths["left"]).hand_model("right")


def test_a_hand_a_two_hand_log_never_saw_is_left_out_of_its_replay(tmp_path):
    path = tmp_path / "right-only.hslog"
    with LogWriter(path, kind="angles", hands=HANDS) as w:
        w.write_angles(0.5, gesture_angles("fist"), hand="right")
    assert len(read_hands(path)["left"]) == 0
    replay = HandsReplay(path)
    assert replay.hands == ("right",) and replay.start == replay.end == 0.5
    with pytest.raises(ValueError, match="no samples to replay"):
        HandsReplay({"left": read_hands(path)["left"]})


def test_hands_replay_takes_untagged_old_logs_as_the_hands_they_are_given_as(tmp_path, rng):
    """Two old logs (no "hand", no handedness) read as right hands; a mapping says which is
    which, and the left one then replays through a left hand model."""
    paths = {}
    for hand in HANDS:
        paths[hand] = tmp_path / f"old-{hand}.hslog"
        with LogWriter(paths[hand], kind="angles") as w:
            w.write_angles(0.0, gesture_angles("cup"))
    with pytest.raises(ValueError, match="are both right-hand logs"):
        HandsReplay(list(paths.values()))
    replay = HandsReplay(paths)
    assert replay.hand_model("left")[0].handedness == "left"
    grids = replay.grids_at([0.0])
    cup = gesture_angles("cup")
    for hand in HANDS:
        np.testing.assert_array_equal(grids[hand][0], HandModel(handedness=hand).grid(cup))


# --- recording two hands --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class HandedJoints(JointsSample):
    """A joints sample that names its hand, as the live sources' samples do (`.hand`)."""

    hand: str | None = None


class Drained:
    """Samples delivered by drain(), once, as a live source delivers them."""

    def __init__(self, samples):
        self.samples = list(samples)

    def drain(self):
        out, self.samples = self.samples, []
        return out


def test_recorder_writes_a_two_hand_source_into_a_two_hand_log(tmp_path, rng):
    joints = rng.normal(scale=40.0, size=(6, 21, 3))
    hands = ["left", "right", None, "left", "right", "right"]
    samples = [HandedJoints(1.0 + 0.01 * k, joints[k], "mediapipe21", hand)
               for k, hand in enumerate(hands)]
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    trackers = Drained([TrackerSample(1.0 + 0.01 * k, station, np.array([station, k, 0.0]), quat)
                        for k in range(6) for station in (1, 2)])
    path = tmp_path / "rec.hslog"
    with LogWriter(path, kind="joints", layout="mediapipe21", units="cm", hands=HANDS) as writer:
        recorder = Recorder(writer, Drained(samples), trackers,
                            station={"left": 1, "right": 2})
        assert recorder.record_pending() == 6
    logs = read_hands(path)
    # A sample that names no hand is the right hand's.
    rows = {"left": [0, 3], "right": [1, 2, 4, 5]}
    for hand, station in (("left", 1), ("right", 2)):
        np.testing.assert_array_equal(logs[hand].joints, joints[rows[hand]])
        np.testing.assert_array_equal(logs[hand].position[:, 0], station)
        np.testing.assert_array_equal(logs[hand].position[:, 1], rows[hand])
    # Into a one-hand writer only its hand's samples go.
    one = tmp_path / "left.hslog"
    with LogWriter(one, kind="joints", layout="mediapipe21", hand="left") as writer:
        recorder = Recorder(writer, Drained(samples))
        assert recorder.record_pending() == 3 and recorder.samples_other_hand == 3
    # (a sample naming no hand goes into any one-hand log, as an untagged glove's always did)
    np.testing.assert_array_equal(read_log(one).joints, joints[[0, 2, 3]])


def test_write_sample_takes_the_samples_hand(tmp_path):
    path = tmp_path / "gloves.hslog"
    with LogWriter(path, sensors=2, hands=HANDS) as writer:
        writer.write_sample(GloveSample(0.0, np.array([1, 2], np.uint8)), hand="left")
        writer.write_sample(GloveSample(0.0, np.array([3, 4], np.uint8)))
        with pytest.raises(ValueError, match="hand: this two-hand log holds left and right"):
            writer.write(0.1, [5, 6])
        with pytest.raises(ValueError, match="time: -0.5 is before the previous left sample's"):
            writer.write(-0.5, [5, 6], hand="left")
    logs = read_hands(path)
    assert logs["left"].raw.tolist() == [[1, 2]] and logs["right"].raw.tolist() == [[3, 4]]
    with LogWriter(tmp_path / "one.hslog", sensors=2, hand="left") as writer:
        with pytest.raises(ValueError, match="hand: this log is of the left hand, got 'right'"):
            writer.write(0.0, [1, 2], hand="right")


# --- old logs -------------------------------------------------------------------------------------


def test_old_one_hand_logs_read_as_before(tmp_path):
    """A log written before hand ids: read_log, read_hands and Replay see it as they did."""
    path = tmp_path / "old.hslog"
    path.write_text(MAGIC + ' {"format":"HSLOG","version":1,"kind":"joints","device":null,'
                    '"joints":2,"layout":null,"units":"mm","rate_hz":null,"clock":"monotonic",'
                    '"created":"2025-01-01T00:00:00Z","calibration":{},"hand_model":{}}\n'
                    "0.0 0 0 0 10 20 30\n0.5 1 2 3 11 21 31 0 0 0 1 0 0 0\n")
    log = read_log(path)
    assert log.hand == "right" and "hand" not in log.header and log.header["version"] == 1
    assert list(read_hands(path)) == ["right"]
    same_log(read_hands(path)["right"], log)
    assert Replay(log).hand() == (HandModel(), None)
    again = tmp_path / "again.hslog"
    write_log(log, again)
    assert "hand" not in header_of(again) and header_of(again)["version"] == 1
    same_log(read_log(again), log)
