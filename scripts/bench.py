"""HandSculpt benchmark: fit, bind and deform side by side with the paper and the targets.

Run through scripts/bench. Prints one Markdown table; every figure is measured in this run.
`--markdown PATH` also writes it, headed by the machine and the date, for docs/performance.md
(which includes docs/performance-table.md).
"""

from __future__ import annotations

import argparse
import datetime
import json
import subprocess
import sys
import tempfile
import os
import platform
from pathlib import Path

import numpy as np

import handsculpt as hs
from bench_common import (
    CoreScene,
    best_of,
    fmt_time,
    median_of,
    time_bind,
    time_deform,
    time_fit,
    time_fit_python,
)
from handsculpt import _core, sample
from handsculpt.devices.simulated import SimulatedGlove
from handsculpt.hand import Calibration, HandModel
from handsculpt.logs import LogWriter, Replay

PAPER_FIT_S = (5e-3, 10e-3)    # Table 1 text: 0.005 s to 0.01 s per fit (SGI Indigo2, 200 MHz)
PAPER_BIND_S = 0.5e-3          # per vertex
PAPER_DEFORM_S = 0.05e-3       # per vertex


def other_blender_rows(sizes) -> list[tuple[str, ...]]:
    """The Blender rows again under the other Python's environment (its own Blender release:
    .venv runs CPython 3.11 and the oldest Blender, .venv-3.13 the newest), when set up."""
    root = Path(__file__).resolve().parent.parent
    here = Path(sys.prefix).resolve()
    others = [root / v for v in (".venv", ".venv-3.13") if (root / v).resolve() != here]
    out = []
    for venv in others:
        python = venv / "bin" / "python"
        if not python.exists():
            continue
        done = subprocess.run([str(python), str(root / "scripts" / "bench_blender.py"), "--json",
                               "--sizes", *map(str, sizes)], capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"bench_blender.py under {python} failed:\n{done.stderr[-2000:]}")
        out += [tuple(row) for row in json.loads(done.stdout.splitlines()[-1])]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--repeats", type=int, default=30, help="deform frames timed per size")
    parser.add_argument("--blender-sizes", type=int, nargs="*", default=[100_000, 1_000_000],
                        help="mesh sizes for the comparison inside Blender (none to skip)")
    parser.add_argument("--markdown", type=Path, metavar="PATH",
                        help="also write the table, headed by the machine and the date, to PATH "
                             "(docs/performance-table.md for the manual)")
    args = parser.parse_args()

    scene = CoreScene.make()
    bind_grid, surface, proj = scene.bind_grid, scene.surface, scene.projection

    # The live path: one glove record -> angles -> 5x5 grid -> 7x7 grid -> refit.
    model, calibration = HandModel(), Calibration.default(22)
    record = SimulatedGlove("grasp").raw_at(0.0)
    def live():
        grid5 = model.grid(calibration.angles(record))
        surface.refit(hs.extend_grid(grid5, 20.0))
    t_live = best_of(live, 2000)
    # The hand model vectorised over a recording: 100k frames of raw bytes to grids.
    frames = SimulatedGlove(sequence=[("flat", 1.0), ("fist", 1.0)]).raw_at(np.arange(100_000) / 100.0)
    t_frames = best_of(lambda: model.grid(calibration.angles(frames)), 3)
    surface.refit(bind_grid)

    # The batch path: a 10 s glove log read from disk, replayed at 30 fps onto a 100k mesh.
    with tempfile.TemporaryDirectory() as tmp:
        log_path = Path(tmp) / "session.hslog.gz"
        glove = SimulatedGlove(sequence=[("flat", 2.0), ("grasp", 3.0), ("fist", 3.0), ("flat", 2.0)],
                               loop=False)
        with LogWriter(log_path, sensors=22, calibration=calibration.to_dict(),
                       hand_model=model.to_dict()) as writer:
            for t in np.arange(0.0, 10.0, 0.01):
                writer.write(t, glove.raw_at(t))
        mesh, _ = sample.uv_sphere(100_000, surface.palm_center + 60.0 * surface.palm_normal, 55.0)
        batch_binding = hs.bind(mesh, surface, proj)
        batch_out = np.empty_like(mesh)

        def batch() -> int:
            frames = 0
            for _, grid5 in Replay(log_path).grids(30.0, model=model, calibration=calibration):
                surface.refit(hs.extend_grid(grid5, 20.0))
                hs.deform(batch_binding, mesh, surface, proj, out=batch_out)
                frames += 1
            return frames

        batch_frames = batch()
        t_batch = best_of(batch, 3)
    surface.refit(bind_grid)

    fit_cpp = time_fit(scene)
    fit_py = time_fit_python(scene)

    rows = [
        ("fit (9x9 control points, C++)", "—", f"{fmt_time(PAPER_FIT_S[0])}–{fmt_time(PAPER_FIT_S[1])}",
         "≤ 5 µs", fmt_time(fit_cpp), "—", ""),
        ("fit through Python `refit()`", "—", "", "", fmt_time(fit_py), "—", ""),
        ("live: glove record → 7x7 grid → refit", "—", "", "", fmt_time(t_live), "—", ""),
        ("hand model: 100k recorded frames → grids", "—", "", "100k in < 1 s", fmt_time(t_frames),
         f"{fmt_time(t_frames / len(frames))} / frame", ""),
        (f"batch: 10 s log (.gz) → {batch_frames} frames at 30 fps, 100k-vertex mesh", "99,906", "",
         "", fmt_time(t_batch), f"{batch_frames / t_batch:,.0f} frames/s", ""),
    ]
    for n in args.sizes:
        vertices = scene.mesh(n)
        n = len(vertices)
        binding, t_bind = time_bind(scene, vertices)
        t_deform = time_deform(scene, binding, vertices, args.repeats)
        t_deform_1 = time_deform(scene, binding, vertices, max(5, args.repeats // 3), threads=1)
        traffic = n * (_core.DEFORM_BYTES_READ + _core.DEFORM_BYTES_WRITTEN)
        src = np.ones(traffic // 2, np.uint8)
        dst = np.empty_like(src)
        _core._parallel_copy(src, dst)
        t_copy = median_of(lambda: _core._parallel_copy(src, dst), args.repeats)

        mapped = f"{binding.mapped_count / n:.0%} mapped"
        bind_target = "1M in ≤ 0.5 s" if n == 1_000_000 else ""
        deform_target = "1M in ≤ 5 ms" if n == 1_000_000 else ""
        rows += [
            (f"bind, {n:,} vertices ({mapped})", f"{n:,}", fmt_time(PAPER_BIND_S * n), bind_target,
             fmt_time(t_bind), fmt_time(t_bind / n), f"{PAPER_BIND_S * n / t_bind:,.0f}x the paper"),
            (f"deform, {n:,} vertices", f"{n:,}", fmt_time(PAPER_DEFORM_S * n), deform_target,
             fmt_time(t_deform), fmt_time(t_deform / n), f"{PAPER_DEFORM_S * n / t_deform:,.0f}x the paper"),
            (f"deform, 1 thread", f"{n:,}", "", "", fmt_time(t_deform_1), fmt_time(t_deform_1 / n), ""),
            (f"bandwidth bound: copy {traffic / 1e6:.1f} MB (all threads)", f"{n:,}", "", "",
             fmt_time(t_copy), f"deform / copy = {t_deform / t_copy:.2f}x", "target ≤ 2.5x"),
        ]

    if args.blender_sizes:
        import bench_batch
        import bench_blender
        import bench_cluster
        import bench_live

        rows += bench_blender.rows(args.blender_sizes, fmt=fmt_time)
        rows += bench_live.rows(args.blender_sizes, fmt=fmt_time)
        rows += other_blender_rows(args.blender_sizes)
        rows += bench_batch.rows(fmt=fmt_time)
        rows += bench_cluster.rows(fmt=fmt_time)
    import bench_import

    rows += bench_import.rows(fmt=fmt_time)
    import bench_camera

    rows += bench_camera.rows(fmt=fmt_time)
    import bench_two_hands

    rows += bench_two_hands.rows(fmt=fmt_time)

    print(machine_line())
    print(f"deform traffic per vertex: {_core.DEFORM_BYTES_READ} B read + "
          f"{_core.DEFORM_BYTES_WRITTEN} B written\n")
    table = markdown_table(rows)
    print(table, end="")
    if args.markdown:
        write_markdown(args.markdown, table)


TABLE_HEADER = ("stage", "vertices", "paper (SGI Indigo², 200 MHz)", "target", "HandSculpt",
                "per vertex, or the alternative", "comparison")


def machine_line() -> str:
    """What the figures depend on: the processor, the CPUs, the kernel threads and the ISA level
    the kernels chose at run time (HANDSCULPT_ISA caps it)."""
    return (f"HandSculpt {hs.__version__} on {platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} CPUs, {hs.get_num_threads()} kernel threads, "
            f"kernels {hs.kernel_isa()}")


def markdown_table(rows) -> str:
    """The rows as one Markdown table under TABLE_HEADER, a line each, ending in a newline."""
    lines = ["| " + " | ".join(TABLE_HEADER) + " |",
             "|" + "|".join("---" for _ in TABLE_HEADER) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def write_markdown(path: Path, table: str, when: datetime.datetime | None = None) -> None:
    """The table for the manual, headed by the machine and the date (UTC), written whole or not at
    all (a temporary file beside PATH, renamed over it): a killed run leaves the old page."""
    from handsculpt.atomic import atomic_open

    when = when or datetime.datetime.now(datetime.timezone.utc)
    head = (f"Measured by `scripts/bench` on {when:%Y-%m-%d} ({when:%H:%M} UTC): {machine_line()}; "
            f"deform traffic per vertex {_core.DEFORM_BYTES_READ} B read + "
            f"{_core.DEFORM_BYTES_WRITTEN} B written.\n\n")
    with atomic_open(path, "w", encoding="utf-8") as f:
        f.write(head + table)

if __name__ == "__main__":
    main()
