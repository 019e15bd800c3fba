"""Nothing of the old README was lost when it moved into the manual: its distinctive figures and
claims, one or more from every section, each appear somewhere in docs/ (line breaks and runs of
spaces count as one space)."""

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"

# Section of the old README -> phrases that must survive the move.
MOVED = {
    "intro": ["fits a smooth parametric surface through the joints of a sensor glove",
              "Virtual 3D Sculpturing with a Parametric Hand Surface"],
    "the two commands": ["`bpy` 4.2.23 LTS from PyPI, the oldest Blender we support, a 520 MB",
                         "downloaded once as a file into `build/hand-model`",
                         "from 100 mm to 69.7 mm and returns to its rest shape",
                         "python -m handsculpt.demo --out out --docs docs"],
    "batch": ["at ±1e-6 mm a run left the mesh unmoved in",
              "about 9 hours at 30 fps", "after 20 s in one line (exit 1)",
              "the test finds none left within 5 s",
              "about 0.4-0.6 GB/s here", "543,532 bytes, the manifest says 543,632",
              "`.NAME.tmp-PID-RANDOM`", "1,288 (85.3%, 55.4 mm)",
              "about 2e-5 mm of float rounding",
              "Blender's import: 6.6-9.0 s", "1.8-2.1 s as OBJ (import: 5.5-6.1 s)"],
    "on a cluster": ["143.2 frames/s, ETA 6 s, 2/2 workers busy",
                     "default 2048 on a cluster", "killing a worker 20 frames into a chunk"],
    "importing": ["A CSV glove map must name 18 or 22 sensors", "(0.75-1.25x",
                  "at 0.69 x the middle finger", "61-64 mm from the knuckles",
                  "scaled so wrist to middle knuckle is 64.6 mm",
                  "a dot product of 0.997 (at least 0.995)", "of the 55 WebXR poses per hand, 45",
                  "kept 82.98 mm at the midpoint", "put bones up to 27 mm off",
                  "records are 75 bytes, the configured output list [2,11,1] ascii gives 54",
                  '"calibration": "glove-calibration.json"',
                  "374 over 3.304 s at 115.4 Hz", "| Quest `poses-left` (55 poses) | left | 55 |"],
    "webcam": ["3,476 vertices mapped, up to 44.9 mm moved", "~126 MB",
               "0.9 / 2.1 / 8.6 mm", "106 ms at rest, 35 ms at 300 mm/s, 14 ms at 1 m/s",
               "from 29 to 17 mm", "finds a hand in 34 of 40", "12.1 ms a frame, 68.5",
               "OpenCV's dnn runs it in 20 ms", "in 3 of 5 frames"],
    "live trackers": ["`ws://127.0.0.1:6437/v6.json`", "port 39539",
                      "(Leap, within 1e-9 mm)", "within 1e-3 mm"],
    "two hands": ["folded 617 faces in the grasp below against 80",
                  "15 × (d_far − d_near) / (d_far + d_near)", "in 4 of the 20 mesh × motion",
                  "(0.42 on the button)", "| all | jump where both hands move"],
    "the core from Python": ["in A/B runs at 1M vertices 1.4-1.6 ms without the check",
                             "(a 1e-9 step moved 329 vertices by 31 mm)",
                             "`handsculpt::core`"],
    "hand input": ["adult bone lengths of Buryanov & Kotiuk",
                   "a 64 MB gzip bomb peaks under 16 MB", "reads in 1.45 s instead of 2.38 s",
                   "bundles nested over 8 deep", "python-osc 1.10.2"],
    "what the core computes": ["12x12 quads per span (73x73 points", "2 of 10,812",
                               "99.99% on noisy ones", "up to\n1,545",
                               "250-350 ms for 1M vertices", "beyond 89.4° from its normal",
                               "below 5% of the hand's size"],
    "the earlier method": ["43437 for the earlier method", "| Button | 701 / 704 |",
                           "28566 pairs summed over the cases"],
    "speed": ["12,503 instructions per refit against 46,019", "5.9 ms a two-hand bundle",
              "took 6.3-7.9 s each", "±30% between runs", "| fit (C++) | 1.24 µs, 1.43 µs |",
              "2.02x and 1.28x on\n4.2.23", "| bind, 999,698 vertices (81% mapped) | 999,698 |",
              "| live camera: sent → mesh updated (lag) | 1,000,000 |",
              "0.85x the target's 11.37 ms"],
    "blender": ["none: Blender 5 has no Intel-Mac build", "| Linux x86-64 | 125.6 MB | 139.3 MB |",
                "manylinux_2_17/2_28", "that read alone cost 2-3 ms at 1M vertices"],
    "fuzzing and mutation": ["77-87 s here", "2.1M inputs", "177 mutants, all killed, in 8.6 min",
                             "2^28 code units"],
    "layout": ["cmake/zig-toolchain.cmake", "addon_camera/", "Licence: GPL-3.0-or-later"],
}


def squeeze(text: str) -> str:
    return re.sub(r"\s+", " ", text)


@pytest.fixture(scope="module")
def manual() -> str:
    return squeeze(" ".join(p.read_text(encoding="utf-8") for p in sorted(DOCS.rglob("*.md"))))


@pytest.mark.parametrize("section", sorted(MOVED))
def test_the_readme_section_s_figures_are_in_the_manual(section, manual):
    assert [p for p in MOVED[section] if squeeze(p) not in manual] == []


def test_the_check_fails_on_a_lost_figure(manual):
    assert squeeze("177 mutants, all killed, in 9.6 min") not in manual
