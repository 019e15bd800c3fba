#!/usr/bin/env python3
"""Builds MediaPipe's hand landmarker model, hand_landmarker.task, for the camera source, offline
at run time: from the two hand models in PyPI's `mediapipe==0.10.21` wheel (the last wheel that
carries them; newer wheels ship no model).

    python scripts/build_hand_model.py OUT_DIR [--wheel FILE] [--download-dir DIR]

1. The wheel: --wheel, else one already in --download-dir, else `pip download --no-deps
   mediapipe==0.10.21` (for CPython 3.11 on manylinux_2_28 x86_64, whatever runs this: it is
   only read as a zip, never installed) into --download-dir (default: a temporary folder).
2. Its mediapipe/modules/palm_detection/palm_detection_full.tflite and
   mediapipe/modules/hand_landmark/hand_landmark_full.tflite, each checked against its SHA-256.
3. Bundled by MediaPipe's own model_asset_bundle_utils (mediapipe 1.2 or later must be
   installed) as hand_detector.tflite + hand_landmarks_detector.tflite in OUT_DIR/
   hand_landmarker.task, with OUT_DIR/hand_landmarker.task.NOTICE (where the files come from,
   and the Apache License 2.0 text the wheel carries).

Idempotent: a .task whose two models already have the right SHA-256 is kept (exit 0, "up to
date"); the NOTICE is rewritten if missing. Exit 1 with a message on any failure.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

VERSION = "0.10.21"
WHEEL = f"mediapipe-{VERSION}-cp311-cp311-manylinux_2_28_x86_64.whl"
TASK = "hand_landmarker.task"
# bundle member name -> (path in the wheel, SHA-256 of the file)
MODELS = {
    "hand_detector.tflite": (
        "mediapipe/modules/palm_detection/palm_detection_full.tflite",
        "1b14e9422c6ad006cde6581a46c8b90dd573c07ab7f3934b5589e7cea3f89a54"),
    "hand_landmarks_detector.tflite": (
        "mediapipe/modules/hand_landmark/hand_landmark_full.tflite",
        "11c272b891e1a99ab034208e23937a8008388cf11ed2a9d776ed3d01d0ba00e3"),
}
LICENSE_IN_WHEEL = f"mediapipe-{VERSION}.dist-info/LICENSE"
NOTICE_HEAD = f"""hand_landmarker.task: MediaPipe's hand landmarker models, unchanged, bundled for HandSculpt.

  hand_detector.tflite            = mediapipe/modules/palm_detection/palm_detection_full.tflite
  hand_landmarks_detector.tflite  = mediapipe/modules/hand_landmark/hand_landmark_full.tflite

from the wheel {WHEEL} (PyPI: mediapipe=={VERSION}), by Google LLC,
https://github.com/google-ai-edge/mediapipe, licensed under the Apache License, Version 2.0
(below, as the wheel carries it). Bundled with MediaPipe's model_asset_bundle_utils by
scripts/build_hand_model.py.

"""


class BuildError(Exception):
    pass


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def task_is_current(path: Path) -> bool:
    """Whether `path` is a bundle holding exactly the two models with the right SHA-256."""
    try:
        with zipfile.ZipFile(path) as bundle:
            if sorted(bundle.namelist()) != sorted(MODELS):
                return False
            return all(sha256(bundle.read(name)) == digest
                       for name, (_, digest) in MODELS.items())
    except (OSError, zipfile.BadZipFile):
        return False


def find_wheel(wheel: Path | None, download_dir: Path) -> Path:
    if wheel is not None:
        if not wheel.is_file():
            raise BuildError(f"{wheel}: no such wheel")
        return wheel
    found = download_dir / WHEEL
    if found.is_file():
        return found
    command = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
               "--python-version", "3.11", "--implementation", "cp", "--abi", "cp311",
               "--platform", "manylinux_2_28_x86_64", f"mediapipe=={VERSION}",
               "-d", str(download_dir)]
    print("build_hand_model: " + " ".join(command), flush=True)
    if subprocess.run(command).returncode != 0 or not found.is_file():
        raise BuildError(f"pip could not download mediapipe=={VERSION} ({WHEEL}) into "
                         f"{download_dir}; pass a downloaded copy with --wheel")
    return found


def read_models(wheel: Path) -> tuple[dict[str, bytes], str]:
    """The two models (bundle name -> bytes), checked, and the wheel's licence text."""
    try:
        with zipfile.ZipFile(wheel) as archive:
            models = {name: archive.read(inner) for name, (inner, _) in MODELS.items()}
            licence = archive.read(LICENSE_IN_WHEEL).decode("utf-8")
    except (OSError, zipfile.BadZipFile, KeyError) as exc:
        raise BuildError(f"{wheel}: not the mediapipe {VERSION} wheel with the hand models "
                         f"({exc})") from None
    for name, (inner, digest) in MODELS.items():
        if sha256(models[name]) != digest:
            raise BuildError(f"{wheel}: {inner} has SHA-256 {sha256(models[name])}, expected "
                             f"{digest}")
    return models, licence


def bundle(models: dict[str, bytes], path: Path) -> None:
    try:
        from mediapipe.tasks.python.metadata.metadata_writers import model_asset_bundle_utils
    except ImportError as exc:
        raise BuildError(f"bundling needs mediapipe 1.2 or later installed ({exc})") from None
    partial = path.with_name(path.name + ".part")
    model_asset_bundle_utils.create_model_asset_bundle(models, str(partial))
    if not task_is_current(partial):
        partial.unlink()
        raise BuildError(f"{partial}: the bundle does not read back with the right models")
    os.replace(partial, path)


def build(out_dir: Path, wheel: Path | None = None, download_dir: Path | None = None) -> str:
    """Builds (or finds current) out_dir/hand_landmarker.task and its NOTICE; returns what it
    did, "built" or "up to date"."""
    out_dir.mkdir(parents=True, exist_ok=True)
    task, notice = out_dir / TASK, out_dir / (TASK + ".NOTICE")
    if task_is_current(task) and notice.is_file():
        return "up to date"
    with tempfile.TemporaryDirectory(prefix="handsculpt-model-") as scratch:
        source = find_wheel(wheel, download_dir or Path(scratch))
        models, licence = read_models(source)
        state = "up to date" if task_is_current(task) else "built"
        if state == "built":
            bundle(models, task)
        notice.write_text(NOTICE_HEAD + licence, encoding="utf-8")
    return state


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("out_dir", type=Path, help="where hand_landmarker.task goes")
    parser.add_argument("--wheel", type=Path, help=f"a downloaded {WHEEL}")
    parser.add_argument("--download-dir", type=Path,
                        help="where to look for / keep the downloaded wheel")
    args = parser.parse_args(argv)
    try:
        state = build(args.out_dir, args.wheel, args.download_dir)
    except BuildError as exc:
        print(f"build_hand_model: {exc}", file=sys.stderr)
        return 1
    print(f"build_hand_model: {args.out_dir / TASK}: {state}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
