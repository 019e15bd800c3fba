"""Shared hands and meshes for the Python tests."""

from __future__ import annotations

import numpy as np
import pytest

import handsculpt as hs
from handsculpt import sample

# Border width used by the tests' hands, in the hand's millimetres.
BORDER = 15.0


def curved_grid7(closure: float = 0.4, border: float = BORDER) -> np.ndarray:
    return hs.extend_grid(sample.grasp_grid(closure), border)


def random_grid7(rng: np.random.Generator, noise: float = 4.0) -> np.ndarray:
    """A hand-like 7x7 grid with random bumps: a flat 7x7 lattice plus noise."""
    i, j = np.meshgrid(np.arange(7.0), np.arange(7.0), indexing="ij")
    grid = np.stack([i * 20.0, j * 25.0, np.zeros_like(i)], axis=-1)
    return grid + rng.normal(scale=noise, size=grid.shape)


def cloud_in_front(surface: hs.HandSurface, n: int, rng: np.random.Generator,
                   depth: tuple[float, float] = (5.0, 60.0)) -> np.ndarray:
    """Points hovering over the hand on its palm side (between the hand and a centre in front)."""
    uv = rng.uniform(0.02, 0.98, size=(n, 2))
    base = surface.evaluate(uv)
    normal = surface.palm_normal
    heights = rng.uniform(*depth, size=(n, 1))
    return (base + heights * normal).astype(np.float32)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def surface() -> hs.HandSurface:
    grid = curved_grid7()
    return hs.HandSurface(grid, *hs.chord_parameters(grid))


@pytest.fixture(autouse=True)
def restore_threads():
    yield
    hs.set_num_threads(0)


def default_sigint() -> None:
    """For subprocess.Popen(preexec_fn=...): SIGINT back to its default in the child, so that the
    interrupt a test sends ends it even when the suite runs as a background job (which starts
    with SIGINT ignored, and a Python started so installs no KeyboardInterrupt handler)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


# The session's exit status, for pytest_unconfigure (pytest_sessionfinish is told it).
_EXIT_STATUS: list[int] = []


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Ends the process once pytest is done, skipping the interpreter's finalization, where
    bpy is imported: bpy as a module before 5.0 can crash there (a Blender bug in bpy_class_free
    once Python-defined classes were registered: test_extension_zips' scripts end themselves for
    it), and did, once in two runs of the whole suite on bpy 4.2.23, as a SIGSEGV after the
    summary (exit status 139 with every test passed) since the suite holds Dask's clients and
    threads too. Every output is flushed first; the exit status is pytest's."""
    import os
    import sys

    if "bpy" not in sys.modules or not _EXIT_STATUS:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_EXIT_STATUS[-1])
