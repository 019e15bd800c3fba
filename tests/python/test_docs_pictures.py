"""The manual's pictures are made by scripts/docs_pictures.py, never by hand: the script runs with
the project's Python as the manual says (the installed package, with its compiled core: the
checkout's python/ has none), writes each picture of docs/img/ it makes, and draws it at the
size the committed one has (the same figure, not an older layout).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")
from PIL import Image  # noqa: E402  (matplotlib's own dependency)

ROOT = Path(__file__).resolve().parents[2]
PICTURES = ("projection-regions.png", "two-hand-weights.png", "replay-hand-mesh.png")


def test_the_script_draws_each_picture_of_the_manual(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "docs_pictures.py"),
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(PICTURES)
    for name in PICTURES:
        with Image.open(tmp_path / name) as made, Image.open(ROOT / "docs" / "img" / name) as kept:
            assert made.size == kept.size, name
