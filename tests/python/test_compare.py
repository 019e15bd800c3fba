"""The comparison report (issue 6) at reduced size: files, columns, rows, meshes, verdict."""

from __future__ import annotations

import csv
import io
import re

import numpy as np
import pytest

from handsculpt import compare


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    result = compare.run(out, quick=True, stream=io.StringIO())
    return out, result


def test_files_exist(report):
    out, result = report
    for name in ("results.csv", "summary.md", "verdict.md", "table1.md"):
        assert (out / name).stat().st_size > 0, name
    for motion in compare.MOTIONS:
        png = out / f"plots-{motion}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.stat().st_size < 150_000


def test_csv_columns_and_rows(report):
    out, result = report
    with open(out / "results.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        assert reader.fieldnames == compare.CSV_COLUMNS
        rows = list(reader)
    frames = 4
    cases = {(r["mesh"], r["motion"], r["region"]) for r in rows}
    assert len(cases) == 2 * 3                       # two meshes, one region per motion in quick
    assert {c[1] for c in cases} == set(compare.MOTIONS)
    for case in cases:
        for method in compare.METHODS:
            got = sorted(int(r["frame"]) for r in rows
                         if (r["mesh"], r["motion"], r["region"]) == case and r["method"] == method)
            assert got == list(range(frames)), (case, method)
    for r in rows:
        assert int(r["extra_self_intersections"]) == (int(r["self_intersections"])
                                                      - int(r["rest_self_intersections"]))
        assert float(r["stretch_max"]) >= float(r["stretch_mean"]) >= 0.0


@pytest.mark.parametrize("target", [529, 2081])
def test_teapot_welded_at_size(target):
    segments = compare.teapot_segments(target)
    v, f = compare.teapot_mesh(segments)
    assert abs(len(v) - target) <= 0.15 * target
    assert len(np.unique(f)) == len(v)                # every vertex used
    assert np.all((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2]))
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert counts.max() <= 2
    assert np.mean(counts == 2) > 0.9                 # welded: most edges are shared


def test_verdict_quotes_summary_numbers(report):
    out, result = report
    verdict = (out / "verdict.md").read_text()
    summary = (out / "summary.md").read_text()
    tables = summary.split("## Verdict")[0]
    assert verdict.strip() in summary
    numbers = set(re.findall(r"(?<![\w.])\d+(?:\.\d+)?(?![\w.])", verdict))
    numbers -= {"0", "0.5", "1"}                      # alpha values
    assert numbers
    cells = set(re.findall(r"(?<![\w.])\d+(?:\.\d+)?(?![\w.])", tables))
    assert numbers <= cells, numbers - cells
    assert ("support the paper's claim" in verdict or "do not support" in verdict
            or "neither support" in verdict)
