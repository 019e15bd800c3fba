"""HandSculpt batch on this machine and on a Dask cluster, on the same work.

Four 5 s glove logs (.gz) replayed at 30 fps onto a 100k-vertex PLY sphere to PC2 and an
Alembic export (the exporter is most of a job's time: the issue's reason for a cluster), then
one 40 s log cut into chunks of 300 frames to PC2 alone, each run three ways: locally with
--jobs 1 (one process, every kernel thread), locally with --jobs 2 (two 'spawn' worker
processes, started by the run, one kernel thread each), and on a distributed.LocalCluster of two
worker processes on loopback (one thread and one kernel thread each, started, and their Blender
processes warmed by a small job, before the run, as a studio's workers are). Every run's PC2s
are checked byte for byte against the --jobs 1 run's, and each run starts after os.sync() (the
disk, not the CPU, bounds a 100k-vertex PC2 here: 1.2 MB a frame). rows() returns the rows for
scripts/bench.py's table.
"""

from __future__ import annotations

import os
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


def _log(path: Path, seconds: float, shift: float) -> Path:
    model, calibration = HandModel(), Calibration.default(22)
    poses = ("flat", "grasp", "fist", "cup")
    sequence = [(poses[(k + int(shift)) % 4], 2.5) for k in range(int(seconds / 2.5))]
    glove = SimulatedGlove(sequence=sequence, loop=False)
    with LogWriter(path, sensors=22, calibration=calibration.to_dict(),
                   hand_model=model.to_dict()) as writer:
        for t in np.arange(0.0, seconds, 0.01):
            writer.write(float(t), glove.raw_at(float(t)))
    return path


def _pc2s(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.pc2"))}


def rows(vertices: int = 100_000, fmt=str):
    """Rows (stage, vertices, paper, target, HandSculpt, note, comparison): frames/s of the
    same work locally (--jobs 1, --jobs 2) and on a 2-worker cluster."""
    from distributed import Client, LocalCluster

    from handsculpt import batch

    out_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        logs = [_log(tmp / f"take{k}.hslog.gz", 5.0, k) for k in range(4)]
        warm = [_log(tmp / "warm.hslog.gz", 0.5, 0), _log(tmp / "warm2.hslog.gz", 0.5, 1)]
        long_log = [_log(tmp / "long.hslog.gz", 40.0, 0)]
        grid = Replay(logs[0]).grids_at([0.0])[0]
        surf = hs.HandSurface(hs.extend_grid(grid, 20.0))
        center = surf.palm_center + HandModel().palm_sign * 60.0 * surf.palm_normal
        verts, faces = sample.uv_sphere(vertices, center * MM, 55.0 * MM)
        mesh = tmp / "sphere.ply"
        write_ply(mesh, verts, faces)
        pc2 = batch.BatchSettings(fps=30.0)
        alembic = batch.BatchSettings(fps=30.0, formats=("pc2", "abc"))
        old = os.environ.get("HANDSCULPT_NUM_THREADS")
        os.environ["HANDSCULPT_NUM_THREADS"] = "1"        # the cluster's workers
        try:
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None)
        finally:
            if old is None:
                del os.environ["HANDSCULPT_NUM_THREADS"]
            else:
                os.environ["HANDSCULPT_NUM_THREADS"] = old
        try:
            with Client(cluster) as client:
                client.wait_for_workers(2, timeout=60)
                address = cluster.scheduler_address
                batch.run_batch(batch.make_jobs(warm, mesh, tmp / "warm", pc2), quiet=True,
                                scheduler=address)
                for work, chunk, settings, label in (
                        (logs, None, alembic, "4 logs x 5 s → PC2 + Alembic export"),
                        (long_log, 300, pc2, "one 40 s log in chunks of 300 → PC2")):
                    ways = (("--jobs 1", {}),
                            ("--jobs 2", {"n_jobs": 2, "chunk_frames": chunk}),
                            ("cluster, 2 workers", {"scheduler": address,
                                                    "chunk_frames": chunk}))
                    figures, reference = [], None
                    for way, kw in ways:
                        out = tmp / f"out-{label[:3]}-{way[:6]}".replace(" ", "")
                        jobs = batch.make_jobs(work, mesh, out, settings)
                        os.sync()                # the last run's writes off the disk first
                        start = time.perf_counter()
                        results = batch.run_batch(jobs, quiet=True, **kw)
                        wall = time.perf_counter() - start
                        bad = [r.error for r in results if not r.ok]
                        if bad:
                            raise RuntimeError(bad[0])
                        frames = sum(r.frames for r in results)
                        pc2s = _pc2s(out)
                        if reference is None:
                            reference = pc2s
                        elif pc2s != reference:
                            raise RuntimeError(f"{way}: the PC2s differ from --jobs 1's")
                        for path in out.iterdir():
                            if path.is_file():
                                path.unlink()
                        figures.append((way, wall, frames))
                    base = figures[0][2] / figures[0][1]
                    text = ", ".join(f"{way} {fmt(wall)} = {frames / wall:,.0f} frames/s"
                                     for way, wall, frames in figures)
                    out_rows.append((
                        f"batch on a cluster: {label} ({figures[0][2]} frames at 30 fps, PLY "
                        f"mesh)", f"{len(verts):,}", "", "",
                        text, "outputs byte-identical across the three; --jobs 2 includes "
                        "starting its processes, the cluster's workers were running",
                        ", ".join(f"{way}: {frames / wall / base:.2f}x"
                                  for way, wall, frames in figures[1:])))
        finally:
            cluster.close()
    return out_rows


if __name__ == "__main__":
    for row in rows():
        print(" | ".join(row))
