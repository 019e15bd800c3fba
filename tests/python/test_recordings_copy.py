"""The recordings the tests use are the shared data as it is: the copies in tests/data/recordings
hold every data file of the shared folders, byte for byte, with their licences."""

from __future__ import annotations

import pytest

from recordings import LEAP, PHOTOS, RECORDINGS, SHARED, WEBXR


def test_each_copied_folder_keeps_its_licence_and_its_recordings():
    assert (LEAP / "LICENSE-Apache-2.0_from_leapmotion_leapjs.txt").is_file()
    assert '"license": "Apache-2.0"' in (LEAP / "package.json").read_text()
    assert (WEBXR / "LICENSE").read_text().startswith("MIT License")
    assert len(list(LEAP.glob("*.json.lz"))) == 4
    assert len(list(WEBXR.glob("poses-*.json"))) == 2
    assert "Apache License" in (PHOTOS / "LICENSE").read_text()
    assert len(list(PHOTOS.glob("*.jpg"))) == 8


@pytest.mark.skipif(SHARED is None, reason="this machine has no shared data folder to compare with")
def test_the_copies_are_the_shared_files_byte_for_byte():
    for folder in ("leap-playback", "webxr-poses", "hand-photos"):
        shared = sorted(p.name for p in (SHARED / folder).iterdir())
        copied = sorted(p.name for p in (RECORDINGS / folder).iterdir())
        assert copied == shared, folder
        for name in shared:
            assert (RECORDINGS / folder / name).read_bytes() == \
                (SHARED / folder / name).read_bytes(), f"{folder}/{name}"
