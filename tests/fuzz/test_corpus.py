"""Replays every file of the Python fuzz corpora (tests/fuzz/<target>/) through its target.

A target lets escape only the documented exceptions of the code it drives (LogFormatError from
the readers, nothing from the device decoders) and checks the contract of what they return
(fuzz/targets.py), so any failure here is a reader that crashed or returned something broken on
that file. Files named finding-* are reproducers of bugs the fuzzers found; seed-* are the hand-
made seeds (fuzz/seeds.py); the rest are inputs the fuzzers kept for their coverage. The C++
corpora (core_*) are replayed by scripts/fuzz through the sanitized C++ targets.

    .venv/bin/python -m pytest tests/fuzz/test_corpus.py -q
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from handsculpt import logs

from fuzz import seeds, targets

CORPUS = Path(__file__).resolve().parent
# Seconds one corpus file may take: each takes milliseconds, so more is a hang (a finding).
REPLAY_TIMEOUT = 20
# Corpora of the C++ targets (cpp/fuzz), replayed by scripts/fuzz, not here.
CPP_TARGETS = ("core_bind_deform", "core_validate")


def _corpus_files() -> list[tuple[str, Path]]:
    return [(name, path) for name in targets.TARGETS
            for path in sorted((CORPUS / name).iterdir()) if path.is_file()]


@pytest.mark.timeout(REPLAY_TIMEOUT)
@pytest.mark.parametrize("name, path", _corpus_files(),
                         ids=lambda value: value.name if isinstance(value, Path) else value)
def test_corpus_file_gives_only_documented_outcomes(name, path):
    # Given one corpus file; when its target reads it; then nothing undocumented escapes.
    targets.TARGETS[name].run(path.read_bytes())


def test_every_corpus_folder_belongs_to_a_target():
    folders = {p.name for p in CORPUS.iterdir() if p.is_dir() and not p.name.startswith("__")}
    assert folders == set(targets.TARGETS) | set(CPP_TARGETS)
    for folder in folders:
        assert any((CORPUS / folder).iterdir()), f"{folder}: empty corpus"


def test_corpus_files_stay_small():
    for folder in CORPUS.iterdir():
        if not folder.is_dir() or folder.name.startswith("__"):
            continue
        cap = targets.TARGETS[folder.name].max_len if folder.name in targets.TARGETS else 4096
        for path in folder.iterdir():
            assert path.stat().st_size <= cap, f"{path}: {path.stat().st_size} bytes > {cap}"


def test_seeds_on_disk_are_what_seeds_py_writes(tmp_path):
    # The seeds are generated; a hand edit of one would be lost on the next run of seeds.py.
    seeds.main(tmp_path)
    for written in tmp_path.rglob("seed-*"):
        kept = CORPUS / written.relative_to(tmp_path)
        assert kept.read_bytes() == written.read_bytes(), kept


def test_seeds_reach_past_the_first_check():
    # A seed that every mode of its target rejects would leave the fuzzer outside the format.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", logs.LogWarning)
        for path in (CORPUS / "log").glob("seed-*"):
            assert all(len(log) >= 1 for log in logs.read_hands(path).values()), path
        for path in (CORPUS / "csv").glob("seed-*"):
            accepted = 0
            for spec, delimiter in targets.CSV_SPECS:
                try:
                    accepted += len(logs.import_csv(path, spec, delimiter=delimiter)) >= 1
                except logs.LogFormatError:
                    pass
            assert accepted >= 1, path


# The checks themselves must be able to fail: each is shown a broken result.


def _glove_log(**changes) -> logs.GloveLog:
    fields = {"header": {"kind": "glove", "sensors": 2}, "times": np.array([0.0, 1.0]),
                  "raw": np.zeros((2, 2), dtype=np.uint8)}
    fields.update(changes)
    return logs.GloveLog(**fields)


def test_check_log_accepts_a_sound_log():
    targets.check_log(_glove_log(), "sound")


@pytest.mark.parametrize("changes, message", [
    ({"times": np.array([1.0, 0.0])}, "times decrease"),
    ({"times": np.array([0.0, np.nan])}, "non-finite times"),
    ({"raw": np.zeros((2, 3), dtype=np.uint8)}, "raw sensor array"),
    ({"position": np.ones((2, 3)), "orientation": np.full((2, 4), 1e200),
          "has_pose": np.array([True, True])}, "cannot be normalised"),
    ({"position": np.array([[np.inf, 0, 0], [0, 0, 0]]), "orientation": np.ones((2, 4)),
          "has_pose": np.array([True, True])}, "non-finite position"),
    ({"skipped": 1}, "skipped 1 lines"),
])
def test_check_log_rejects_a_broken_log(changes, message):
    with pytest.raises(targets.InvariantError, match=message):
        targets.check_log(_glove_log(**changes), "broken")


def test_check_log_unit_asks_for_normalised_quaternions():
    log = _glove_log(position=np.zeros((2, 3)), orientation=np.full((2, 4), 0.6),
                     has_pose=np.array([True, True]))
    targets.check_log(log, "as written")
    with pytest.raises(targets.InvariantError, match="quaternion of length"):
        targets.check_log(log, "imported", unit=True)


def test_bundle_framing_check_reads_osc_sizes():
    message = b"/a\x00\x00,\x00\x00\x00"
    good = b"#bundle\x00" + bytes(8) + len(message).to_bytes(4, "big") + message
    assert not targets._bundle_broken(good)
    assert targets._bundle_broken(good[:-4])                          # element runs past the end
    assert targets._bundle_broken(b"#bundle\x00" + bytes(8) + b"\xff\xff\xff\xf8" + message)
    assert targets._bundle_broken(b"#bundle\x00" + bytes(4))          # no time tag
