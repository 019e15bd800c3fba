"""One fixed bind and deform, the same on every platform: tests/python/test_windows.py computes it
here with the Linux core and under wine with the Windows core (`python bind_deform.py OUT`, which
writes each array as OUT/NAME.npy), and compares the arrays.

The inputs are the package's own: a UV sphere mesh in front of the palm, and the hand of the
simulated glove (its default calibration and the default hand model) in the flat pose to bind
and in a grasp to deform to, through both projections. Nothing random, no threads (one thread:
the same order of work on both sides).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import handsculpt as hs
from handsculpt import sample
from handsculpt.devices.simulated import SimulatedGlove
from handsculpt.hand import HandModel

BORDER_MM = 15.0
# Bind in the flat pose, deform to the grasp: the glove's sequence is flat for 1 s, then
# blends to the grasp over 1 s, held after.
SEQUENCE = [("flat", 1.0), ("grasp", 1.0)]
BIND_AT, DEFORM_AT = 0.5, 3.0


def _grid(glove: SimulatedGlove, t: float) -> np.ndarray:
    """The glove's hand at t s as the extended 7x7 grid the surface is fitted to."""
    return hs.extend_grid(HandModel().grid_from_raw(glove.raw_at(t), glove.calibration),
                          BORDER_MM)


def compute() -> dict[str, np.ndarray]:
    """The arrays to compare, by name: the mesh, and for each projection the binding (its
    parameters, weights and mapped flags) and the deformed vertices."""
    hs.set_num_threads(1)
    glove = SimulatedGlove(sequence=SEQUENCE, loop=False)
    grid = _grid(glove, BIND_AT)
    rest = hs.HandSurface(grid, *hs.chord_parameters(grid))
    moved = hs.HandSurface(grid, *hs.chord_parameters(grid))
    moved.refit(_grid(glove, DEFORM_AT))        # the bind-time parameters, the new grid
    centre = rest.evaluate(np.array([[0.5, 0.5]]))[0] + 60.0 * rest.palm_normal
    vertices, _ = sample.uv_sphere(2000, center=centre, radius=45.0)
    out = {"vertices": vertices}
    for name, projection in (("central", hs.CentralProjection.from_palm(rest, -150.0)),
                             ("parallel", hs.ParallelProjection.from_palm(rest))):
        binding = hs.bind(vertices, rest, projection)
        out[f"{name}-uv"] = np.asarray(binding.uv)
        out[f"{name}-weight"] = np.asarray(binding.weight)
        out[f"{name}-mapped"] = np.asarray(binding.mapped)
        out[f"{name}-deformed"] = hs.deform(binding, vertices, moved, projection)
    return out


def main(folder: str) -> int:
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    arrays = compute()
    for name, array in arrays.items():
        np.save(out / f"{name}.npy", array)
    print(f"isa {hs.kernel_isa()}")
    print(f"wrote {len(arrays)} arrays to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
