"""The live network sources inside real Blender (bpy): receive -> grid -> mesh, per source.

For each source (OSC, the Leap WebSocket, VMC, the camera) its real receiver is fed by its real sender or
emulator over loopback, one frame at a time: the frame is sent, the loop waits (polling every
0.2 ms, as a timer that never sleeps would) for the receiver's reader thread to deliver it, then
does what the add-on's tick does on Blender's thread: the source's newest sample -> the 5x5 grid
(`joints_to_grid`), then the mesh (blender.deform_object: fit, deform, the attribute write) and
the depsgraph's evaluation of the modifier. Timed per frame:
- "receive → grid": the part on Blender's thread before the mesh (drain, latest, the grid);
- "sent → mesh updated": from just before the send to the evaluated mesh, i.e. the wire, the
  reader thread's parse, the grid and the mesh together. The add-on's timer runs at the
  source's rate (60 Hz for these: feeds.base.clamp_rate), so in Blender a frame may also wait
  up to one tick (16.7 ms) for the timer; that wait is the timer's, not the source's, and is
  left out here.
What a source adds to Blender's frame is "receive -> grid" (the target: under 5 ms); the lag
less the mesh (grid -> evaluated mesh, the same work whatever the source) is the wire and the
receiver's reader thread (and, for the camera, its tracker, a process of its own).
Medians (and the 95th percentile of the lag) over `frames` frames after 3 to warm up, at each
mesh size. rows() returns the rows for scripts/bench.py's table; run alone it prints them.
"""

from __future__ import annotations

import argparse
import contextlib
import socket
import time
from pathlib import Path

import numpy as np

from bench_common import fmt_time

POLL_S = 0.0002


def _wait_new(source, count: int, timeout: float = 2.0) -> None:
    deadline = time.perf_counter() + timeout
    while source.stats.samples <= count:
        if time.perf_counter() > deadline:
            raise RuntimeError(f"{source.name}: frame not received in {timeout} s "
                               f"({source.stats.last_error})")
        time.sleep(POLL_S)


def _grid_now(source):
    from handsculpt.joint_layouts import joints_to_grid

    source.drain()
    sample = source.latest()
    return joints_to_grid(sample.joints, sample.layout), sample.hand


def measure_source(bpy, hsb, source, send, n: int, frames: int) -> dict:
    """Seconds per frame: {"grid": median receive -> grid, "lag": median sent -> mesh,
    "lag95": its 95th percentile, "mesh": median grid -> evaluated mesh}. source: a started
    receiver; send(k): sends frame k now."""
    import bench_blender
    from handsculpt import sample as samples
    import handsculpt as hs
    from handsculpt.hand import HandModel

    count = source.stats.samples
    send(0)
    _wait_new(source, count)
    grid0, hand = _grid_now(source)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    hsb.clear_cache()
    anchor = hsb.ensure_anchor()
    mm = bench_blender.MM
    anchor.scale = (mm, mm, mm)
    bpy.context.view_layer.update()
    settings = hsb.BindSettings(border_mm=20.0, center_distance_mm=250.0)
    surface = hs.HandSurface(hs.extend_grid(grid0, settings.border_mm))
    palm = HandModel(handedness=hand or "right").palm_sign
    center = surface.palm_center + palm * 60.0 * surface.palm_normal
    vertices, faces = samples.uv_sphere(n, center * mm, 55.0 * mm)
    obj = bench_blender._mesh_object(bpy, "live", vertices, faces)
    hsb.bind_object(obj, anchor, grid0, settings, palm_sign=palm)
    bench_blender._evaluate(bpy, obj)
    grid_s, lag_s, mesh_s = [], [], []
    for k in range(1, frames + 4):
        count = source.stats.samples
        start = time.perf_counter()
        send(k)
        _wait_new(source, count)
        got = time.perf_counter()
        grid, _ = _grid_now(source)
        gridded = time.perf_counter()
        hsb.deform_object(obj, anchor, grid)
        bench_blender._evaluate(bpy, obj)
        done = time.perf_counter()
        if k > 3:
            grid_s.append(gridded - got)
            lag_s.append(done - start)
            mesh_s.append(done - gridded)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return {"grid": float(np.median(grid_s)), "lag": float(np.median(lag_s)),
            "lag95": float(np.percentile(lag_s, 95)), "mesh": float(np.median(mesh_s))}


@contextlib.contextmanager
def osc_source():
    """An OscHand fed by an OscSender: the simulated glove's grids, one per frame."""
    from handsculpt.devices.osc import OscHand, OscSender
    from handsculpt.devices.simulated import SimulatedGlove
    from handsculpt.hand import Calibration, HandModel

    model, calibration = HandModel(), Calibration.default(22)
    glove = SimulatedGlove(sequence=[("flat", 1.0), ("grasp", 1.0)], loop=True)
    with OscHand("127.0.0.1", 0) as osc:
        osc.wait_listening(2.0)
        with OscSender("127.0.0.1", osc.port) as sender:
            def send(k: int) -> None:
                sender.send_grid(model.grid(calibration.angles(glove.raw_at(0.05 * k))))
            yield osc, send


RECORDINGS = Path(__file__).resolve().parent.parent / "tests" / "data" / "recordings" / \
    "leap-playback"


def _grab_frames() -> list:
    from handsculpt.emulate.leap import load_frames

    return [f for f in load_frames(RECORDINGS / "grab.json.lz") if f.get("hands")]


@contextlib.contextmanager
def leap_source():
    """A LeapSource connected to the Leap emulator, which sends the shared `grab` recording's
    frames one by one as WebSocket text (the service's JSON, parsed by the client)."""
    import json

    from handsculpt.devices.leap_ws import LeapSource
    from handsculpt.emulate.leap import LeapEmulator

    texts = [json.dumps(f) for f in _grab_frames()]
    with LeapEmulator([], port=0) as emulator, LeapSource("127.0.0.1", emulator.port) as leap:
        if not emulator.wait_clients(1, timeout=10.0):
            raise RuntimeError("the Leap client did not connect to the emulator")
        yield leap, lambda k: emulator.send_raw(texts[k % len(texts)])


@contextlib.contextmanager
def vmc_source():
    """A VmcHand fed by the VMC emulator: the `grab` hand (imported) as a performer's bundles,
    the whole body's bones down to the fingers, both hands (the left one mirrored)."""
    from handsculpt.devices.vmc import VmcHand
    from handsculpt.emulate.vmc import VmcEmulator
    from handsculpt.logs import GloveLog
    from handsculpt.logs.importers.leap import import_leap

    right = max(import_leap(RECORDINGS / "grab.json.lz"), key=len)
    left = GloveLog(header={**right.header, "hand": "left", "hand_model": {"handedness": "left"}},
                    times=right.times, joints=right.joints * np.array([-1.0, 1.0, 1.0]))
    with VmcHand("127.0.0.1", 0) as vmc:
        vmc.wait_listening(2.0)
        with VmcEmulator({"left": left, "right": right}, port=vmc.port) as emulator, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            # The bundles are made before the clock starts: the emulator's inverse kinematics
            # are the sender's work, not the receiver's.
            bundles = [emulator.datagram(k) for k in range(len(emulator.frames))]
            yield vmc, lambda k: sock.sendto(bundles[k % len(bundles)], ("127.0.0.1", vmc.port))


@contextlib.contextmanager
def camera_source():
    """The camera's tracker (handsculpt.camera.Tracker: frame read, MediaPipe, placement, the
    One Euro filter) on the shared photos' clip (scripts/bench_camera.py), each frame's hand
    sent over OSC as the tracker process sends it: the lag starts before the frame is read."""
    import tempfile

    import bench_camera
    from handsculpt.camera.source import Tracker
    from handsculpt.devices.osc import OscHand, OscSender

    with tempfile.TemporaryDirectory() as tmp, OscHand("127.0.0.1", 0) as osc:
        clip = Path(tmp) / "photos.avi"
        bench_camera._clip(clip)
        osc.wait_listening(2.0)
        tracker = Tracker(video=clip)
        try:
            with OscSender("127.0.0.1", osc.port) as sender:
                def send(k: int) -> None:
                    while True:
                        result = tracker.step()
                        if result is None:
                            raise RuntimeError("the photo clip ended")
                        if result.hands:
                            sender.send_hands(result.hands, "mediapipe21")
                            return
                yield osc, send
        finally:
            tracker.close()


SOURCES = {"OSC": osc_source, "Leap": leap_source, "VMC": vmc_source, "camera": camera_source}


def rows(sizes=(100_000, 1_000_000), frames: int = 40, fmt=str) -> list[tuple[str, ...]]:
    import bpy

    import handsculpt.blender as hsb

    import bench_camera

    out = []
    for name, make in SOURCES.items():
        missing = bench_camera._missing() if name == "camera" else None
        if missing:
            out.append((f"live {name}: skipped ({missing})", "", "", "", "", "", ""))
            continue
        for n in sizes:
            with make() as (source, send):
                m = measure_source(bpy, hsb, source, send, n, frames)
            rest = "tracker, wire, reader" if name == "camera" else "wire, reader"
            out.append((f"live {name}: receive → grid, on Blender's thread", f"{n:,}", "",
                        "≤ 5 ms added to the frame", fmt(m["grid"]), "", ""))
            out.append((f"live {name}: sent → mesh updated (lag)", f"{n:,}", "", "",
                        fmt(m["lag"]), f"95%: {fmt(m['lag95'])}",
                        f"the mesh {fmt(m['mesh'])}, the rest ({rest}) "
                        f"{fmt(m['lag'] - m['mesh'])}"))
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--frames", type=int, default=40)
    args = parser.parse_args()
    for row in rows(args.sizes, args.frames, fmt=fmt_time):
        print("| " + " | ".join(row) + " |")
