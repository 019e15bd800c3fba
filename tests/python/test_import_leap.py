"""Leap Motion playback import: the LZString decoder and the importer on the four shared
recordings as they are, and on synthetic recordings of the hand model with known answers."""

import json
import time
import warnings

import numpy as np
import pytest
from handsculpt.handedness import palm_normal
from handsculpt.joint_layouts import joints_to_grid
from handsculpt.logs import LogFormatError, read_log, write_log
from handsculpt.logs.importers import lzstring
from handsculpt.logs.importers.handedness_check import HandednessWarning
from handsculpt.logs.importers.leap import import_leap, read_leap_json
from handsculpt.logs.importers.lzstring import LZStringError, decompress_from_base64
from joint_hands import joints21, leap_hand, model_grid, rotation
from recordings import LEAP

DATA = LEAP
# By name as str sorts it (a Windows path sorts ignoring case).
FILES = sorted(DATA.glob("*.json.lz"), key=lambda p: p.name)
# Knuckle-to-tip lengths measured on the shared files (data README), thumb..little, mm.
LENGTHS = ((92, 96), (84, 89), (88, 93), (84, 89), (66, 69))


def test_the_four_shared_files_are_there():
    assert [f.name for f in FILES] == ["HandSplay-110fps.json.lz", "grab.json.lz",
                                       "pinch.json.lz", "wave.json.lz"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_lzstring_decodes_the_shared_files_to_the_json_they_describe(path):
    start = time.perf_counter()
    text = decompress_from_base64(path.read_text())
    assert time.perf_counter() - start < 5.0
    value = json.loads(text)
    # The metadata was written by the recorder, independently of the frames it counts.
    assert value["metadata"]["frames"] == len(value["frames"])
    assert value["metadata"]["protocolVersion"] == 6


def test_lzstring_refuses_damage_with_its_position():
    text = FILES[-1].read_text()
    with pytest.raises(LZStringError, match="ends before its end code"):
        decompress_from_base64(text[: len(text) // 2])
    with pytest.raises(LZStringError, match=r"character 5: '\*'"):
        decompress_from_base64(text[:5] + "*" + text[6:])
    assert decompress_from_base64("") == ""
    assert decompress_from_base64("  \n") == ""


_BASE64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"


def _lz_bomb(codes: int) -> str:
    """LZString base64 of 'a' then `codes` codes each naming the entry about to be made (the
    string before plus its own first character): 'a' * (1 + 2 + ... + (codes + 1)) out."""
    bits = [0, 0] + [(97 >> k) & 1 for k in range(8)]     # code 0, then the literal 'a'
    entries, width, enlarge = 4, 3, 4
    for _ in range(codes):
        bits += [(entries >> k) & 1 for k in range(width)]
        entries += 1
        enlarge -= 1
        if enlarge == 0:
            enlarge, width = 1 << width, width + 1
    bits += [(2 >> k) & 1 for k in range(width)] + [0] * 6
    return "".join(_BASE64[int("".join(map(str, bits[i:i + 6])), 2)]
                   for i in range(0, len(bits) - 5, 6))


def test_lzstring_output_is_capped_against_a_quadratic_blow_up():
    # 1000 codes (2 KB of text) make 501501 characters; each code one longer than the last.
    bomb = _lz_bomb(1000)
    assert len(bomb) < 2100
    assert decompress_from_base64(bomb) == "a" * (1001 * 1002 // 2)
    with pytest.raises(LZStringError, match=r"character \d+: the text decompresses to more than "
                       "100000 characters"):
        decompress_from_base64(bomb, max_length=100_000)
    assert decompress_from_base64(bomb, max_length=1001 * 1002 // 2) == "a" * 501501


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_shared_recordings_import_as_a_right_hand_with_adult_fingers(path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no HandednessWarning for the file's own label
        logs = import_leap(path)
    raw = read_leap_json(path)["frames"]
    assert len(logs) == 1
    log = logs[0]
    head = log.header
    assert head["kind"] == "joints" and head["layout"] == "mediapipe21" and head["units"] == "mm"
    assert head["hand_model"] == {"handedness": "right"} and head["handedness_source"] == "data"
    assert head["source"] == {"format": "leap", "file": path.name}
    assert head["take"] == head["takes"] == 1 and head["frames_without_hand"] == 0
    assert head["clock"] == "recording" and 105 < head["rate_hz"] < 120
    assert "wrist" in head["wrist"] and len(log) == len(raw)
    np.testing.assert_allclose(log.times, [f["timestamp"] * 1e-6 for f in raw])
    grid = joints_to_grid(log.joints, "mediapipe21")
    lengths = np.linalg.norm(np.diff(grid[:, :, 1:], axis=2), axis=-1).sum(axis=-1)
    low, high = np.array(LENGTHS).T
    assert (lengths > low - 0.5).all() and (lengths < high + 0.5).all()
    # The grid's palm normal, for the hand the file has, agrees with Leap's own.
    leap_normal = np.array([f["hands"][0]["palmNormal"] for f in raw])
    right = np.einsum("nk,nk->n", palm_normal(grid, "right"), leap_normal)
    assert np.mean(right > 0.9) > 0.95
    assert np.mean(np.einsum("nk,nk->n", palm_normal(grid, "left"), leap_normal) < -0.9) > 0.95
    # The estimated wrist lies behind the middle knuckle by a hand's metacarpal.
    metacarpal = np.linalg.norm(log.joints[:, 9] - log.joints[:, 0], axis=-1)
    assert (metacarpal > 55).all() and (metacarpal < 70).all()


def test_a_shared_right_hand_declared_left_warns_naming_the_file_and_frames():
    with pytest.warns(HandednessWarning, match=r"wave\.json\.lz: hand declared left.* 111 of "
                      r"111 frames .*palm normal.*frames 0, 1, 2, 3, 4, \.\.\."):
        logs = import_leap(FILES[-1], hand="left")
    assert logs[0].header["hand_model"] == {"handedness": "left"}
    assert logs[0].header["handedness_source"] == "declared"


def _write(tmp_path, frames, name="rec.json"):
    path = tmp_path / name
    path.write_text(json.dumps({"metadata": {"protocolVersion": 6}, "frames": frames}))
    return path


def _frame(stamp, hands):
    frame = {"timestamp": stamp, "hands": [], "pointables": []}
    for hand, pointables in hands:
        frame["hands"].append(hand)
        frame["pointables"] += pointables
    return frame


def test_a_known_rotation_of_a_known_hand_gives_the_rotated_grid_and_wrist(tmp_path):
    r = rotation([1.0, 2.0, -0.5], 70.0)
    offset = np.array([10.0, 200.0, -30.0])
    right = joints21("right", "grasp")
    left = joints21("left", "point")
    frames = []
    for k in range(6):
        hands = [leap_hand(right, r, offset, hand_id=5 + (k > 2), kind="right")]  # the id changes
        if k % 2:
            hands.insert(0, leap_hand(left, r, offset + 100, hand_id=9, kind="left"))
        frames.append(_frame(1_000_000 + 9_000 * k, hands))
    frames.insert(3, _frame(1_020_000, []))                   # no hand: skipped and counted
    logs = import_leap(_write(tmp_path, frames))
    assert [log.header["hand_model"]["handedness"] for log in logs] == ["left", "right"]
    assert [len(log) for log in logs] == [3, 6]
    assert all(log.header["frames_without_hand"] == 1 for log in logs)
    np.testing.assert_allclose(logs[1].times, 1.0 + 0.009 * np.arange(6))
    for log, handedness, gesture, shift in ((logs[0], "left", "point", offset + 100),
                                            (logs[1], "right", "grasp", offset)):
        want = model_grid(handedness, gesture) @ r.T + shift
        got = joints_to_grid(log.joints, "mediapipe21")
        # The model's middle metacarpal lies along the hand's direction and has the proportion
        # the estimate assumes: the wrist comes back exactly, and so does column 0.
        np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), atol=1e-9)
        np.testing.assert_allclose(log.joints[:, 0], np.broadcast_to(shift, (len(log), 3)),
                                   atol=1e-9)


def test_a_clock_that_restarts_splits_into_takes_or_is_refused_naming_the_frame(tmp_path):
    hand = leap_hand(joints21(), np.eye(3), np.zeros(3), 1, "right")
    stamps = [5_000_000, 5_010_000, 5_020_000, 100, 10_100]
    path = _write(tmp_path, [_frame(s, [hand]) for s in stamps])
    takes = import_leap(path)
    assert [(log.header["take"], log.header["takes"], len(log)) for log in takes] == \
        [(1, 2, 3), (2, 2, 2)]
    with pytest.raises(LogFormatError, match=r"rec\.json: frame 3: time 0\.0001 s is before"):
        import_leap(path, split=False)


def test_bad_input_is_a_clear_error(tmp_path):
    hand, pointables = leap_hand(joints21(), np.eye(3), np.zeros(3), 1, "right")
    with pytest.raises(LogFormatError, match="frame 0: hand 1: no finger of type 4"):
        import_leap(_write(tmp_path, [_frame(0, [(hand, pointables[:4])])]))
    broken = [dict(p) for p in pointables]
    broken[2]["dipPosition"] = [1.0, "x", 2.0]
    with pytest.raises(LogFormatError, match=r"frame 0: hand 1 finger 2: 'dipPosition': expected "
                       "3 finite numbers"):
        import_leap(_write(tmp_path, [_frame(0, [(hand, broken)])]))
    with pytest.raises(LogFormatError, match="frame 0: hand 'type'"):
        import_leap(_write(tmp_path, [_frame(0, [({**hand, "type": "both"}, pointables)])]))
    with pytest.raises(LogFormatError, match="frame 0: joint coordinates not finite"):
        import_leap(_write(tmp_path, [_frame(0, [({**hand, "direction": [0, 0, 0]}, pointables)])]))
    with pytest.raises(LogFormatError, match="no frame with a hand"):
        import_leap(_write(tmp_path, [_frame(0, [])]))
    with pytest.raises(LogFormatError, match="packed playback frames"):
        import_leap(_write(tmp_path, [[1, 2, 3]]))
    junk = tmp_path / "junk.json.lz"
    junk.write_text("not lz string!")
    with pytest.raises(LogFormatError, match=r"junk\.json\.lz: neither JSON nor LZString"):
        import_leap(junk)
    with pytest.raises(ValueError, match="hand: expected"):
        import_leap(junk, hand="both")


def test_hostile_fields_are_clear_errors_not_crashes(tmp_path):
    # Fuzzing found each (tests/fuzz/leap/finding-*): a TypeError, an OverflowError, a numpy
    # overflow or Python's int-parsing ValueError escaped instead of a LogFormatError.
    hand, pointables = leap_hand(joints21(), np.eye(3), np.zeros(3), 1, "right")
    with pytest.raises(LogFormatError, match="frame 0: 'pointables': expected a list, got 5"):
        import_leap(_write(tmp_path, [{"timestamp": 0, "hands": [hand], "pointables": 5}]))
    # A finger whose type is not a number is no finger (here the thumb is then missing).
    odd = [{**p, "type": [p["type"]]} if p["type"] == 0 else p for p in pointables]
    with pytest.raises(LogFormatError, match="frame 0: hand 1: no finger of type 0"):
        import_leap(_write(tmp_path, [_frame(0, [(hand, odd)])]))
    far = [{**p, "tipPosition": [1e308, -1e308, 0.0]} if p["type"] == 2 else p for p in pointables]
    with pytest.raises(LogFormatError, match=r"hand 1 finger 2: 'tipPosition': expected 3 finite "
                       r"numbers within ±1e\+12"):
        import_leap(_write(tmp_path, [_frame(0, [(hand, far)])]))
    huge = tmp_path / "huge.json"
    for digits in (400, 4400):      # past float's range; past Python's int-parsing limit
        huge.write_text(json.dumps({"frames": [_frame(0, [(hand, pointables)])]}).replace(
            '"timestamp": 0', '"timestamp": ' + "9" * digits))
        with pytest.raises(LogFormatError, match="frame 0: time inf s is not finite"):
            import_leap(huge)


def test_the_names_of_fields_are_made_only_for_an_error(tmp_path, monkeypatch):
    # Issue 20: "hand 3 finger 1" built for every field of every frame is work thrown away on a
    # valid file (the per-value message pattern of issue 10's ValidateFinite).
    from handsculpt.logs.importers import leap

    made = []
    where = leap._where
    monkeypatch.setattr(leap, "_where", lambda *args: made.append(args) or where(*args))
    assert sum(len(log) for log in import_leap(LEAP / "wave.json.lz")) == 111
    assert made == []
    hand, pointables = leap_hand(joints21(), np.eye(3), np.zeros(3), 7, "right")
    broken = [dict(p) for p in pointables]
    broken[3]["pipPosition"] = [1.0, 2.0]
    with pytest.raises(LogFormatError, match=r"frame 1: hand 7 finger 3: 'pipPosition': expected "
                       "3 finite numbers"):
        import_leap(_write(tmp_path, [_frame(0, [(hand, pointables)]),
                                      _frame(1, [(hand, broken)])]))
    assert made == [(7, 3)]
    with pytest.raises(LogFormatError, match=r"frame 0: hand 7: 'palmNormal': expected 3"):
        import_leap(_write(tmp_path, [_frame(0, [({**hand, "palmNormal": None}, pointables)])]))


def test_a_file_made_to_blow_up_is_refused_at_the_cap(tmp_path, monkeypatch):
    monkeypatch.setattr(lzstring, "MAX_LENGTH", 100_000)
    bomb = tmp_path / "bomb.json.lz"
    bomb.write_text(_lz_bomb(1000))
    with pytest.raises(LogFormatError, match=r"bomb\.json\.lz: neither JSON nor LZString base64: "
                       r"character \d+: the text decompresses to more than 100000"):
        import_leap(bomb)


def test_an_imported_recording_writes_and_reads_back_unchanged(tmp_path):
    (log,) = import_leap(FILES[-1])
    write_log(log, tmp_path / "wave.hslog.gz")
    back = read_log(tmp_path / "wave.hslog.gz")
    np.testing.assert_array_equal(back.joints, log.joints)
    np.testing.assert_array_equal(back.times, log.times)
    for key in ("source", "hand_model", "handedness_source", "wrist", "take", "takes",
                "frames_without_hand", "layout", "units"):
        assert back.header[key] == log.header[key]
