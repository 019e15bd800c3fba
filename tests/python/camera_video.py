"""Test videos for the camera source, written with OpenCV from the shared hand photos.

The photos differ in size, so each is letterboxed (scaled to fit, centred on black) into one
frame size. MJPG in .avi: this OpenCV writes and reads it back with every frame; mp4v is not in
every OpenCV build.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

PHOTOS = Path(__file__).resolve().parents[3] / "shared" / "data" / "hand-photos"
if not PHOTOS.is_dir():
    PHOTOS = Path("/work/shared/data/hand-photos")
SIZE = (512, 512)          # width, height
FPS = 30.0


def photos() -> list[Path]:
    found = sorted(PHOTOS.glob("*.jpg"))
    if len(found) != 8:
        raise FileNotFoundError(f"{PHOTOS}: expected the 8 shared hand photos, found {len(found)}")
    return found


def letterbox(image: np.ndarray, size=SIZE) -> np.ndarray:
    import cv2
    width, height = size
    scale = min(width / image.shape[1], height / image.shape[0])
    w, h = int(round(image.shape[1] * scale)), int(round(image.shape[0] * scale))
    out = np.zeros((height, width, 3), np.uint8)
    x, y = (width - w) // 2, (height - h) // 2
    out[y:y + h, x:x + w] = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    return out


def write_video(path: Path, images, hold: int = 5, fps: float = FPS, size=SIZE) -> Path:
    """Writes BGR `images` (each held `hold` frames) as an MJPG .avi; returns the path."""
    import cv2
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    if not writer.isOpened():
        raise OSError(f"{path}: OpenCV cannot write MJPG video")
    for image in images:
        frame = letterbox(image, size)
        for _ in range(hold):
            writer.write(frame)
    writer.release()
    return path


def photo_clip(path: Path, hold: int = 5, photos_=None) -> Path:
    """The shared photos in name order, each held `hold` frames."""
    import cv2
    return write_video(path, [cv2.imread(str(p)) for p in (photos_ or photos())], hold)


def blank_clip(path: Path, frames: int = 20) -> Path:
    """A clip with no hand: grey frames with a few dark rectangles."""
    image = np.full((SIZE[1], SIZE[0], 3), 128, np.uint8)
    image[100:200, 50:300] = 40
    image[300:450, 320:480] = 220
    return write_video(path, [image], frames)
