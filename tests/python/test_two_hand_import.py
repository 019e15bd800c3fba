"""Two hands from the importers and in `handsculpt info`, as a user runs them: the real command
in a subprocess on the shared WebXR poses recorded on a Quest (copies in tests/data/recordings),
and logs read back from disk. Every log an importer makes says its hand; `import --both` writes
one two-hand log per take; info describes each hand of a two-hand log."""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import handsculpt as hs
from handsculpt.logs import HANDS, HandsReplay, read_hands, read_log
from handsculpt.logs.importers.csv_import import import_csv_logs
from handsculpt.logs.importers.webxr import import_webxr
from recordings import LEAP, WEBXR

PYTHONPATH = str(Path(hs.__file__).parent.parent)
POSES = {hand: WEBXR / f"poses-{hand}.json" for hand in HANDS}


def cli(*args):
    env = dict(os.environ, PYTHONPATH=PYTHONPATH)
    return subprocess.run([sys.executable, "-m", "handsculpt", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=120)


def same_samples(a, b) -> None:
    for name in ("times", "joints", "has_pose"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name


def test_every_importer_names_the_hand_in_the_header(tmp_path):
    for hand in HANDS:
        (log,) = import_webxr(POSES[hand])
        assert log.header["hand"] == hand == log.hand
    path = tmp_path / "glove.csv"
    names = [f"s{k}" for k in range(18)]      # a glove map gives 18 or 22 sensors
    path.write_text(",".join(["t", *names]) + "\n0.0" + ",128" * 18 + "\n0.1" + ",129" * 18 + "\n")
    (log,) = import_csv_logs(path, hand="left", columns={"time": "t", "sensors": names})
    assert log.header["hand"] == "left" and log.header["handedness_source"] == "declared"
    done = cli("import", "leap", LEAP / "grab.json.lz", "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    assert read_log(tmp_path / "grab.hslog.gz").header["hand"] == "right"


def test_import_both_of_the_quest_poses_gives_one_two_hand_log(tmp_path):
    both, apart = tmp_path / "both", tmp_path / "apart"
    done = cli("import", "webxr", POSES["left"], POSES["right"], "--both", "--out", both)
    assert done.returncode == 0, done.stderr
    assert [p.name for p in both.iterdir()] == ["poses.hslog.gz"]
    assert "two hands: left: 55 samples" in done.stdout
    done = cli("import", "webxr", POSES["left"], POSES["right"], "--out", apart)
    assert done.returncode == 0, done.stderr
    logs = read_hands(both / "poses.hslog.gz")
    assert list(logs) == ["left", "right"]
    for hand in HANDS:
        one = read_log(apart / f"poses-{hand}.hslog.gz")
        log = logs[hand]
        assert log.hand == hand == one.hand and len(log) == 55
        assert log.header["hand_model"] == {"handedness": hand}
        assert log.header["source"] == {"format": "webxr", "file": f"poses-{hand}.json"}
        same_samples(log, one)
        np.testing.assert_array_equal(log.times, np.arange(55.0))     # one pose a second
    # The file's lines interleave the hands pose by pose, the left first.
    text = gzip.decompress((both / "poses.hslog.gz").read_bytes()).decode()
    tags = [line.split(" ", 1)[0] for line in text.splitlines()[1:]]
    assert tags == ["left", "right"] * 55
    a = HandsReplay(both / "poses.hslog.gz").grids_at(np.arange(0, 54, 0.25))
    b = HandsReplay([apart / "poses-right.hslog.gz", apart / "poses-left.hslog.gz"]).grids_at(
        np.arange(0, 54, 0.25))
    for hand in HANDS:
        assert a[hand].tobytes() == b[hand].tobytes()


def test_a_file_of_both_hands_imports_as_one_two_hand_log_or_two(tmp_path):
    """One WebXR recording whose frames hold both hands (the Quest poses, a left and a right
    frame each second, in one file)."""
    frames = []
    for k in range(55):
        for hand in HANDS:
            frame = json.loads(POSES[hand].read_text())[k]
            frames.append({"handedness": frame["handedness"], "time": 1000.0 * k,
                           "jointPositions": frame["jointPositions"]})
    path = tmp_path / "session.json"
    path.write_text(json.dumps(frames))
    done = cli("import", "webxr", path, "--out", tmp_path / "apart")
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in (tmp_path / "apart").iterdir()) == [
        "session.left.hslog.gz", "session.right.hslog.gz"]
    done = cli("import", "webxr", path, "--both", "--out", tmp_path / "both")
    assert done.returncode == 0, done.stderr
    logs = read_hands(tmp_path / "both" / "session.hslog.gz")
    for hand in HANDS:
        same_samples(logs[hand], read_log(tmp_path / "apart" / f"session.{hand}.hslog.gz"))
        np.testing.assert_array_equal(logs[hand].times, np.arange(55.0))
    info = cli("info", tmp_path / "both" / "session.hslog.gz")
    assert info.returncode == 0, info.stderr
    assert "session.hslog.gz: a two-hand log (left, right)" in info.stdout
    assert "  left hand\n" in info.stdout and "  right hand\n" in info.stdout
    assert info.stdout.count("samples    55 over 54 s") == 2


def test_info_json_describes_each_hand(tmp_path):
    done = cli("import", "webxr", POSES["left"], POSES["right"], "--both", "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    info = cli("info", "--json", tmp_path / "poses.hslog.gz")
    assert info.returncode == 0, info.stderr
    (described,) = json.loads(info.stdout)
    assert described["hands"] == ["left", "right"]
    for hand in HANDS:
        one = described["per_hand"][hand]
        assert one["samples"] == 55 and one["duration_s"] == 54.0
        assert one["handedness"] == {"hand": hand, "source": "data"}
        assert one["range_check"]["violations"] == []
        assert one["hand_size"]["all_in_adult_range"]


def test_import_both_refuses_two_files_of_one_hand_naming_both(tmp_path):
    copy = tmp_path / "again-left.json"
    copy.write_bytes(POSES["left"].read_bytes())
    done = cli("import", "webxr", POSES["left"], copy, "--both", "--out", tmp_path / "out")
    assert done.returncode == 1
    assert f"--both: {POSES['left']} and {copy} both hold a left hand for take 1" in done.stderr
    assert not (tmp_path / "out").exists()


def test_import_both_of_a_one_hand_recording_keeps_a_one_hand_log(tmp_path):
    done = cli("import", "leap", LEAP / "grab.json.lz", "--both", "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    log = read_log(tmp_path / "grab.right.hslog.gz")
    assert log.header["version"] == 1 and log.hand == "right"


def test_pair_hands_names_the_file_with_two_logs_of_one_hand():
    from handsculpt import importing

    items = importing.import_file("webxr", POSES["left"])
    path = str(POSES["left"])
    try:
        importing.pair_hands([(path, items), (path, items)])
    except ValueError as exc:
        assert str(exc) == f"--both: {path} holds two left hands for take 1"
    else:
        raise AssertionError("pair_hands paired two left hands")
    (paired,) = importing.pair_hands([(path, items),
                                      (str(POSES["right"]),
                                       importing.import_file("webxr", POSES["right"]))])
    assert paired.name == "poses.hslog.gz" and list(paired.logs) == ["left", "right"]
    assert paired.sources == (path, str(POSES["right"]))
