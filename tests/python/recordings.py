"""Where the tests find the recordings of real hands made by others: the repository's copies in
tests/data/recordings/ (the same bytes as the project's shared data; see its README)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RECORDINGS = ROOT / "tests" / "data" / "recordings"
LEAP = RECORDINGS / "leap-playback"
WEBXR = RECORDINGS / "webxr-poses"
PHOTOS = RECORDINGS / "hand-photos"
# The project's shared data beside the checkout, where this machine has it.
SHARED = next((p for p in (ROOT / "shared" / "data", ROOT.parent / "shared" / "data",
                           Path("/work/shared/data")) if p.is_dir()), None)
