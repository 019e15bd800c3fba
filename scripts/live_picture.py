"""The README's picture of the live trackers (docs/live-trackers.png): a real recorded hand, sent
live through both new sources, driving a mesh.

1. The shared Leap recording `grab` (a real person closing their hand) is served by the Leap
   emulator over a real WebSocket and read by `LeapSource`, the client the add-on uses.
2. The same recording, imported (`import_leap`), is sent by the VMC emulator as a performer's
   bone bundles over UDP and read back by `VmcHand` (forward kinematics from the root).
3. A sphere bound in front of the open hand's palm (hs.bind, P_c 250 mm out) is deformed by the
   Leap hand of three moments of the grasp (hs.deform).

Each panel: the Leap hand (solid) and the VMC hand (dashed: the same joints; the tips are placed
by the VMC receiver's rule, Unity having no tip bone) and the sphere, coloured by how far each
vertex moved. Run with the project's Python: `.venv/bin/python scripts/live_picture.py`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RECORDING = ROOT / "tests" / "data" / "recordings" / "leap-playback" / "grab.json.lz"
BORDER_MM, DC_MM, SPHERE_MM, AHEAD_MM = 20.0, 250.0, 30.0, 45.0
# mediapipe21's bones: each finger's chain from the wrist.
CHAINS = [[0, 1, 2, 3, 4], [0, 5, 6, 7, 8], [0, 9, 10, 11, 12], [0, 13, 14, 15, 16],
          [0, 17, 18, 19, 20], [5, 9, 13, 17]]


def _wait(predicate, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError("the live source did not deliver in time")
        time.sleep(0.005)


def live_hands(picks: list[int]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(Leap joints, VMC joints), (21, 3) mm each, of the recording's frames `picks` (indices
    among its frames with a hand), both received live over loopback."""
    from handsculpt.devices.leap_ws import LeapSource
    from handsculpt.devices.vmc import VmcHand
    from handsculpt.emulate.leap import LeapEmulator, load_frames
    from handsculpt.emulate.vmc import VmcEmulator
    from handsculpt.logs.importers.leap import import_leap

    frames = [f for f in load_frames(RECORDING) if f.get("hands")]
    leap_joints = []
    with LeapEmulator([], port=0) as emulator, LeapSource("127.0.0.1", emulator.port) as leap:
        if not emulator.wait_clients(1):
            raise RuntimeError("the Leap client did not connect")
        for k in picks:
            count = leap.stats.samples
            emulator.send_raw(json.dumps(frames[k]))
            _wait(lambda: leap.stats.samples > count)
            leap_joints.append(leap.latest("right").joints)
    log = max(import_leap(RECORDING, split=False), key=len)
    vmc_joints = []
    with VmcHand("127.0.0.1", 0) as vmc:
        vmc.wait_listening(2.0)
        with VmcEmulator({"right": log}, port=vmc.port) as sender:
            for k in picks:
                count = vmc.stats.samples
                sender.send(k)
                _wait(lambda: vmc.stats.samples > count)
                vmc_joints.append(vmc.latest("right").joints)
    return leap_joints, vmc_joints


def deformed(joints: list[np.ndarray]):
    """(rest vertices, [deformed vertices], mapped count, faces) of a sphere bound to the first
    hand and deformed by each."""
    import handsculpt as hs
    from handsculpt import sample
    from handsculpt.hand import HandModel
    from handsculpt.joint_layouts import joints_to_grid

    grids = [hs.extend_grid(joints_to_grid(j, "mediapipe21"), BORDER_MM) for j in joints]
    surface = hs.HandSurface(grids[0], *hs.chord_parameters(grids[0]))
    sign = HandModel(handedness="right").palm_sign
    normal = sign * np.asarray(surface.palm_normal)
    centre = np.asarray(surface.palm_center)
    rest, faces = sample.uv_sphere(3000, centre + (AHEAD_MM + SPHERE_MM) * normal, SPHERE_MM)
    projection = hs.CentralProjection(centre + DC_MM * normal)
    binding = hs.bind(rest, surface, projection, refine=True)
    out = []
    for grid in grids:
        surface.refit(grid)
        out.append(hs.deform(binding, rest, surface, projection))
    return rest, out, binding.mapped_count, faces


def render(leap, vmc, rest, shapes, mapped, labels, out_png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from handsculpt.atomic import atomic_open

    every = np.concatenate([*leap, *shapes])
    middle = 0.5 * (every.min(axis=0) + every.max(axis=0))
    half = 0.5 * float((every.max(axis=0) - every.min(axis=0)).max()) * 0.9
    fig = plt.figure(figsize=(12, 4.6), dpi=110)
    for i, (a, b, shape, label) in enumerate(zip(leap, vmc, shapes, labels)):
        ax = fig.add_subplot(1, len(leap), i + 1, projection="3d")
        moved = np.linalg.norm(shape - rest, axis=1)
        ax.scatter(shape[:, 0], shape[:, 2], shape[:, 1], c=moved, cmap="viridis", s=1.5,
                   vmin=0.0, vmax=max(1.0, float(max(np.linalg.norm(s - rest, axis=1).max()
                                                    for s in shapes))))
        for chain in CHAINS:
            ax.plot(a[chain, 0], a[chain, 2], a[chain, 1], "-", color="#c0392b", lw=2.0)
            ax.plot(b[chain, 0], b[chain, 2], b[chain, 1], "--", color="#2c3e50", lw=1.0)
        ax.set_title(f"{label}: up to {moved.max():.1f} mm moved", fontsize=10)
        for axis, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), middle[[0, 2, 1]]):
            axis(m - half, m + half)
        ax.set_xlabel("x mm")
        ax.set_ylabel("z mm")
        ax.set_zlabel("y mm (up)")
        ax.view_init(elev=18, azim=-62)
    fig.suptitle(f"The shared Leap recording 'grab', live: the Leap WebSocket client (red) and "
                 f"the VMC receiver (dashed) give the same hand;\na {len(rest):,}-vertex sphere "
                 f"bound to the open hand ({mapped:,} vertices mapped) follows the grasp",
                 fontsize=10)
    fig.tight_layout()
    with atomic_open(out_png) as f:
        fig.savefig(f, format="png")
    plt.close(fig)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "live-trackers.png")
    args = parser.parse_args(argv)
    from handsculpt.emulate.leap import load_frames

    count = len([f for f in load_frames(RECORDING) if f.get("hands")])
    picks = [0, count // 2, count - 1]
    leap, vmc = live_hands(picks)
    keep = [j for j in range(21) if j % 4 != 0 or j == 0]          # all but the tips
    gap = max(float(np.abs(a[keep] - b[keep]).max()) for a, b in zip(leap, vmc))
    rest, shapes, mapped, _ = deformed(leap)
    labels = [f"frame {k + 1} of {count}" for k in picks]
    render(leap, vmc, rest, shapes, mapped, labels, args.out)
    print(f"{args.out}: Leap and VMC joints (tips aside) agree within {gap:.2e} mm; "
          f"{mapped} of {len(rest)} vertices mapped; moved up to "
          f"{max(float(np.linalg.norm(s - rest, axis=1).max()) for s in shapes):.1f} mm")


if __name__ == "__main__":
    main()
