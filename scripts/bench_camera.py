"""The camera tracker's per-frame cost on a clip made from the shared hand photos, stage by stage:
frame read (OpenCV, from an MJPG file), MediaPipe's hand landmarker (looking for two hands, as
the tracker does), the pinhole placement, the
One Euro filter and the OSC send (to an OscHand listening on loopback, as the add-on's is), then
the whole loop's throughput. rows() returns the rows for scripts/bench.py's table; run alone it
prints them.

Needs the camera part (scripts/setup: mediapipe, OpenCV, the hand model) and handsculpt.camera;
without them rows() gives one row that says what is missing.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PHOTOS = ROOT.parent / "shared" / "data" / "hand-photos"
if not PHOTOS.is_dir():
    PHOTOS = Path("/work/shared/data/hand-photos")
# The clip: every photo letterboxed into one frame size and held for HOLD frames at FPS.
SIZE = (640, 480)
HOLD = 10
FPS = 30.0


def _clip(path: Path) -> int:
    """Writes the photo clip (MJPG .avi); returns its frame count."""
    import cv2

    photos = sorted(PHOTOS.glob("*.jpg"))
    if not photos:
        raise FileNotFoundError(f"{PHOTOS}: no hand photos")
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, SIZE)
    if not writer.isOpened():
        raise OSError(f"{path}: OpenCV cannot write MJPG video")
    width, height = SIZE
    for photo in photos:
        image = cv2.imread(str(photo))
        scale = min(width / image.shape[1], height / image.shape[0])
        w, h = int(image.shape[1] * scale), int(image.shape[0] * scale)
        frame = np.zeros((height, width, 3), np.uint8)
        x, y = (width - w) // 2, (height - h) // 2
        frame[y:y + h, x:x + w] = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        for _ in range(HOLD):
            writer.write(frame)
    writer.release()
    return len(photos) * HOLD


def _missing() -> str | None:
    try:
        from handsculpt.camera import find_model, require_packages

        require_packages()
        find_model()
    except (ImportError, FileNotFoundError) as exc:
        return str(exc)
    return None


def measure() -> dict:
    """Seconds per frame of each stage (lists, one entry per frame where the stage ran), the
    frames, the hands found and the loop's wall time."""
    from handsculpt.camera import OneEuroFilter, place_hand
    from handsculpt.camera.frames import FrameReader
    from handsculpt.camera.landmarker import Landmarker
    from handsculpt.camera.placement import reference_length_mm
    from handsculpt.devices.osc import OscHand, OscSender

    stages: dict[str, list[float]] = {"read": [], "landmarker": [], "placement": [],
                                      "filter": [], "osc send": [], "frame": []}
    with tempfile.TemporaryDirectory() as tmp, OscHand(port=0) as receiver:
        clip = Path(tmp) / "photos.avi"
        frames = _clip(clip)
        receiver.wait_listening(2.0)
        smoothing = OneEuroFilter()
        reference = reference_length_mm(1.0)
        detected = 0
        # Two hands, as the tracker looks for (camera.source: even when it follows one).
        with FrameReader(video=clip) as reader, Landmarker(hands=2) as landmarker, \
                OscSender(port=receiver.port) as sender:
            loop_start = time.perf_counter()
            while True:
                t0 = time.perf_counter()
                frame = reader.read()
                if frame is None:
                    break
                t1 = time.perf_counter()
                detections = landmarker.detect(frame.rgb, frame.time)
                t2 = time.perf_counter()
                stages["read"].append(t1 - t0)
                stages["landmarker"].append(t2 - t1)
                placed = None
                if detections:
                    detected += 1
                    d = detections[0]
                    placed = place_hand(d.world, d.image, (frame.rgb.shape[1],
                                                           frame.rgb.shape[0]),
                                        skeleton_mm=reference)
                    t3 = time.perf_counter()
                    stages["placement"].append(t3 - t2)
                if placed is not None:
                    t3 = time.perf_counter()
                    joints = smoothing.filter(frame.time, placed)
                    t4 = time.perf_counter()
                    sender.send_joints(joints, "mediapipe21")
                    t5 = time.perf_counter()
                    stages["filter"].append(t4 - t3)
                    stages["osc send"].append(t5 - t4)
                stages["frame"].append(time.perf_counter() - t0)
            wall = time.perf_counter() - loop_start
    return {"stages": stages, "frames": frames, "detected": detected, "wall": wall}


def rows(fmt) -> list[tuple[str, ...]]:
    missing = _missing()
    if missing is not None:
        return [("camera tracker: not measured", "—", "", "", "—", missing[:120], "")]
    result = measure()
    stages, frames = result["stages"], result["frames"]
    label = f"{frames} frames ({len(sorted(PHOTOS.glob('*.jpg')))} photos x {HOLD}, " \
            f"{SIZE[0]}x{SIZE[1]})"
    out = []
    for name in ("read", "landmarker", "placement", "filter", "osc send"):
        times = stages[name]
        if not times:
            continue
        out.append((f"camera tracker: {name}, per frame", "—", "",
                    "≤ 30 ms" if name == "landmarker" else "", fmt(float(np.median(times))),
                    f"p95 {fmt(float(np.percentile(times, 95)))} over {len(times)} frames", ""))
    frame_times = stages["frame"]
    out.append((f"camera tracker: whole frame, {label}", "—", "", "≥ 30 frames/s",
                fmt(float(np.median(frame_times))),
                f"{frames / result['wall']:.1f} frames/s, a hand in "
                f"{result['detected']}/{frames}", ""))
    return out


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "scripts"))
    from bench_common import fmt_time

    for row in rows(fmt_time):
        print("| " + " | ".join(row) + " |")
    os._exit(0)          # MediaPipe's dispatcher can fail at interpreter exit after close()
