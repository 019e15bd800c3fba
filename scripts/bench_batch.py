"""HandSculpt batch (handsculpt.batch, the `handsculpt batch` command) on a 100k-vertex mesh.

A 10 s glove log (.gz) replayed at 30 fps onto a PLY sphere through the whole job as the command
runs it: Blender imports the mesh, the object is bound as the add-on binds, frames stream to a
PC2 cache; then the same with an Alembic export of the animation through Blender's exporter.
rows() returns the rows for scripts/bench.py's table.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

import handsculpt as hs
from handsculpt import sample
from handsculpt.devices.simulated import SimulatedGlove
from handsculpt.hand import Calibration, HandModel
from handsculpt.logs import LogWriter, Replay
from handsculpt.plyio import write_ply

MM = 0.001  # the default anchor: hand mm -> metres


def _share(part: float, total: float) -> str:
    return f"{100.0 * part / total:.0f}%"


def rows(vertices: int = 100_000, fmt=str, repeats: int = 2):
    """Rows (stage, vertices, paper, target, HandSculpt, note, comparison): batch frames per
    second end to end, with the share of the time in our code (log, bind maths, deform, PC2
    write) and in Blender (mesh import, the bind's attribute writes, export)."""
    from handsculpt import batch

    model, calibration = HandModel(), Calibration.default(22)
    out_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        log_path = tmp / "session.hslog.gz"
        glove = SimulatedGlove(sequence=[("flat", 2.0), ("grasp", 3.0), ("fist", 3.0),
                                         ("flat", 2.0)], loop=False)
        with LogWriter(log_path, sensors=22, calibration=calibration.to_dict(),
                       hand_model=model.to_dict()) as writer:
            for t in np.arange(0.0, 10.0, 0.01):
                writer.write(float(t), glove.raw_at(float(t)))
        grid = Replay(log_path).grids_at([0.0])[0]
        surf = hs.HandSurface(hs.extend_grid(grid, 20.0))
        center = surf.palm_center + model.palm_sign * 60.0 * surf.palm_normal
        verts, faces = sample.uv_sphere(vertices, center * MM, 55.0 * MM)
        mesh_path = tmp / "sphere.ply"
        write_ply(mesh_path, verts, faces)
        n = len(verts)
        for formats, label in ((("pc2",), "PC2"), (("pc2", "abc"), "PC2 + Alembic export")):
            settings = batch.BatchSettings(fps=30.0, formats=formats)
            best = None
            for k in range(repeats):
                job = batch.make_jobs([log_path], mesh_path, tmp / f"out{k}", settings)[0]
                start = time.perf_counter()
                result = batch.run_job(job)
                wall = time.perf_counter() - start
                if not result.ok:
                    raise RuntimeError(result.error)
                if best is None or wall < best[0]:
                    best = (wall, result)
            wall, result = best
            t = result.timings
            blender = t.get("import_s", 0.0) + t.get("export_s", 0.0)
            ours = wall - blender
            frames = result.frames
            out_rows.append((
                f"batch job: 10 s log (.gz) → {frames} frames at 30 fps, PLY mesh → {label}",
                f"{n:,}", "", "", f"{fmt(wall)} = {frames / wall:,.0f} frames/s",
                f"ours {_share(ours, wall)} (bind incl. its attribute writes {fmt(t['bind_s'])}, frames "
                f"{fmt(t['frames_s'])} of which PC2 write {fmt(t['write_s'])}); Blender "
                f"import {_share(t['import_s'], wall)}, export {_share(t.get('export_s', 0.0), wall)}",
                f"{frames / t['frames_s']:,.0f} frames/s in the frame loop"))
    return out_rows


if __name__ == "__main__":
    for row in rows():
        print(" | ".join(row))
