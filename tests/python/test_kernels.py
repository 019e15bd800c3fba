"""The deform kernels of every instruction set (cpp/src/kernels) against each other.

Each set runs in its own process (HANDSCULPT_ISA caps the run-time choice, which is made once per
process) on the same binding; the baseline is the reference. FMA contraction changes rounding, so
the sets agree to float32 precision, not bit for bit."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import handsculpt as hs

LEVELS = ["baseline", "v3", "v4"]

CHILD = r"""
import json, sys
import numpy as np
import handsculpt as hs
from handsculpt import sample

rng = np.random.default_rng(7)
grid = hs.extend_grid(sample.grasp_grid(0.5), 15.0)
surface = hs.HandSurface(grid, *hs.chord_parameters(grid))
uv = rng.uniform(0.02, 0.98, size=(6000, 2))
points = (surface.evaluate(uv) + rng.uniform(5, 60, size=(6000, 1)) * surface.palm_normal)
points = points.astype(np.float32)
order = np.argsort(rng.random(len(points)))      # a shuffled copy: the gathered (listed) path
moved = hs.extend_grid(sample.grasp_grid(0.9), 15.0)
result = {"isa": hs.kernel_isa(), "rest": points.astype(float).tolist(),
          "order": order.tolist()}
for name, projection in (("central", hs.CentralProjection.from_palm(surface, -150.0)),
                         ("parallel", hs.ParallelProjection.from_palm(surface))):
    for shuffled in (False, True):
        verts = points[order] if shuffled else points
        binding = hs.bind(verts, surface, projection)
        deformed = hs.HandSurface(grid, *hs.chord_parameters(grid))
        deformed.refit(moved)
        out = hs.deform(binding, verts, deformed, projection)
        result[f"{name}-{'shuffled' if shuffled else 'sorted'}"] = out.astype(float).tolist()
json.dump(result, sys.stdout)
"""


def run_with(level: str) -> dict:
    env = dict(os.environ, HANDSCULPT_ISA=level)
    done = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


@pytest.fixture(scope="module")
def results() -> dict[str, dict]:
    return {level: run_with(level) for level in LEVELS}


def test_the_cap_is_obeyed_and_the_choice_reported(results):
    best = results["v4"]["isa"]              # no effective cap: the CPU's widest set
    assert best in LEVELS
    assert results["baseline"]["isa"] == "baseline"
    assert results["v3"]["isa"] in ("baseline", "v3")
    assert LEVELS.index(results["v3"]["isa"]) <= LEVELS.index(best)
    assert hs.kernel_isa() == best or os.environ.get("HANDSCULPT_ISA")


@pytest.mark.parametrize("level", ["v3", "v4"])
@pytest.mark.parametrize("case", ["central-sorted", "central-shuffled", "parallel-sorted",
                                  "parallel-shuffled"])
def test_every_instruction_set_gives_the_baseline_result(results, level, case):
    reference = np.array(results["baseline"][case])
    got = np.array(results[level][case])
    assert reference.shape == got.shape == (6000, 3) and np.isfinite(got).all()
    np.testing.assert_allclose(got, reference, rtol=0, atol=2e-3)


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("mode", ["central", "parallel"])
def test_the_hand_moves_the_mesh_and_vertex_order_does_not_matter(results, level, mode):
    r = results[level]
    rest = np.array(r["rest"])
    order = np.array(r["order"])
    sorted_out = np.array(r[f"{mode}-sorted"])
    shuffled_out = np.array(r[f"{mode}-shuffled"])
    # The closing hand moves most vertices by millimetres: not a comparison of rest meshes.
    moved = np.linalg.norm(sorted_out - rest, axis=1)
    assert np.median(moved) > 1.0
    # Vertex k of the shuffled mesh is vertex order[k] of the sorted one.
    np.testing.assert_allclose(shuffled_out, sorted_out[order], rtol=0, atol=2e-3)
