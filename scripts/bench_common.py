"""What the benchmarks share: the timing helpers and the core rows' measurements (fit, bind,
deform on the benchmark's hand), so that scripts/bench.py's table and scripts/bench_ab.py's
A/B comparison time exactly the same thing.

Imports handsculpt from wherever the running process finds it: bench-ab runs these functions
once per build, each in its own process with that build's package first on its path.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

import handsculpt as hs
from handsculpt import _core, sample

FIT_REPEATS = 200_000       # refits one C++ fit figure averages over
FIT_PY_REPEATS = 2000       # Python refit() calls, the fastest kept


def best_of(fn, repeats: int) -> float:
    """The fastest of `repeats` timed calls (the least disturbed by a shared machine)."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def median_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def fmt_time(seconds: float) -> str:
    if seconds < 1e-6:
        return f"{seconds * 1e9:.0f} ns"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.2f} µs"
    if seconds < 1.0:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


@dataclasses.dataclass
class CoreScene:
    """The benchmark's hand: the grasp at rest (bind) and closing (frame), both with a 20 mm
    border, the surface fitted to the bind grid with chord-length parameters, P_c 250 mm in
    front of the palm, and the centre of the test meshes 60 mm in front of it."""

    bind_grid: np.ndarray
    frame_grid: np.ndarray
    surface: hs.HandSurface
    projection: object
    center: np.ndarray

    @classmethod
    def make(cls) -> CoreScene:
        bind_grid = hs.extend_grid(sample.grasp_grid(0.0), 20.0)
        frame_grid = hs.extend_grid(sample.grasp_grid(0.6), 20.0)
        surface = hs.HandSurface(bind_grid, *hs.chord_parameters(bind_grid))
        projection = hs.CentralProjection.from_palm(surface, 250.0)
        center = surface.palm_center + 60.0 * surface.palm_normal
        return cls(bind_grid, frame_grid, surface, projection, center)

    def mesh(self, n: int) -> np.ndarray:
        """A UV sphere of about n vertices (radius 55 mm) around the meshes' centre."""
        vertices, _ = sample.uv_sphere(n, self.center, 55.0)
        return vertices


def time_fit(scene: CoreScene, repeats: int = FIT_REPEATS, batches: int = 1) -> float:
    """Seconds per refit of the 9x9 control points to the frame grid, timed inside C++: the
    mean over `repeats` refits (scripts/bench), or with batches > 1 the fastest batch's mean of
    `batches` batches of repeats / batches refits each (bench-ab: a batch the machine's other
    work preempted is dropped rather than averaged in)."""
    if batches > 1:
        each = max(1, repeats // batches)
        seconds = min(_core._time_refit(scene.surface, scene.frame_grid, each)
                      for _ in range(batches))
        scene.surface.refit(scene.bind_grid)
        return seconds
    seconds = _core._time_refit(scene.surface, scene.frame_grid, repeats)
    scene.surface.refit(scene.bind_grid)
    return seconds


def time_fit_python(scene: CoreScene, repeats: int = FIT_PY_REPEATS) -> float:
    """Seconds per refit through Python's HandSurface.refit(), the fastest of `repeats`."""
    seconds = best_of(lambda: scene.surface.refit(scene.frame_grid), repeats)
    scene.surface.refit(scene.bind_grid)
    return seconds


def time_bind(scene: CoreScene, vertices: np.ndarray, repeats: int | None = None):
    """(the binding, the fastest bind of `vertices` of `repeats`: 3 from 1M vertices, else 5)."""
    if repeats is None:
        repeats = 3 if len(vertices) >= 1_000_000 else 5
    binding = hs.bind(vertices, scene.surface, scene.projection)
    return binding, best_of(lambda: hs.bind(vertices, scene.surface, scene.projection), repeats)


def time_deform(scene: CoreScene, binding, vertices: np.ndarray, repeats: int,
                threads: int = 0) -> float:
    """Median seconds of `repeats` deforms of `vertices` to the frame grid into a reused buffer,
    on `threads` kernel threads (0: the default, all)."""
    scene.surface.refit(scene.frame_grid)
    out = np.empty_like(vertices)
    hs.set_num_threads(threads)
    try:
        hs.deform(binding, vertices, scene.surface, scene.projection, out=out)  # warm up
        return median_of(lambda: hs.deform(binding, vertices, scene.surface, scene.projection,
                                           out=out), repeats)
    finally:
        hs.set_num_threads(0)
        scene.surface.refit(scene.bind_grid)
