"""Where the hand landmarker model is, and whether the camera part's packages are installed.

The model (`hand_landmarker.task`, MediaPipe's palm detector and hand landmark model bundled, both
Apache-2.0) is never downloaded at run time: `scripts/setup` (or `scripts/build_hand_model.py`)
builds it from the `mediapipe==0.10.21` wheel and puts it in the package's data folder. The
environment variable HANDSCULPT_HAND_MODEL points at another copy.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["MODEL_ENV", "MODEL_NAME", "find_model", "require_packages"]

MODEL_ENV = "HANDSCULPT_HAND_MODEL"
MODEL_NAME = "hand_landmarker.task"
# The packages the camera part imports at run time: import name -> what pip installs.
PACKAGES = {"cv2": "opencv-python-headless", "mediapipe": "mediapipe"}


def _package_model() -> Path:
    return Path(__file__).resolve().parent.parent / "data" / MODEL_NAME


def find_model() -> Path:
    """The model file: $HANDSCULPT_HAND_MODEL if set, else handsculpt/data/hand_landmarker.task.
    FileNotFoundError saying how to build it when neither is there."""
    named = os.environ.get(MODEL_ENV)
    if named:
        path = Path(named).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"{MODEL_ENV}={named}: no such file (the hand landmarker "
                                    f"model, {MODEL_NAME})")
        return path
    path = _package_model()
    if path.is_file():
        return path
    raise FileNotFoundError(
        f"the hand landmarker model is not installed: {path} is missing. Run scripts/setup, or "
        f"`python scripts/build_hand_model.py {path.parent}`, or set {MODEL_ENV} to a "
        f"{MODEL_NAME}")


def require_packages() -> None:
    """Imports OpenCV and MediaPipe once; ImportError "the camera part is not installed: ..."
    naming what is missing and how to install it (the add-on shows the text as it is)."""
    missing = []
    for module, package in PACKAGES.items():
        try:
            __import__(module)
        except ImportError as exc:
            missing.append(f"{package} ({exc})")
    if missing:
        names = " ".join(PACKAGES[m] for m in PACKAGES)
        raise ImportError(f"the camera part is not installed: missing {'; '.join(missing)}. "
                          f"Run scripts/setup, or `pip install {names}`")
