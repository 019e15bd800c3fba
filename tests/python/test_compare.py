"""The comparison report (issue 6) at reduced size: files, columns, rows, meshes, verdict."""

from __future__ import annotations

import csv
import io
import json
import re

import numpy as np
import pytest

from handsculpt.paper import compare


QUICK_FRAMES = 4                                   # compare.run's frames in quick mode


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


# --- content: what the files say, recomputed from the inputs and from each other -----------------

def read_rows(out) -> list[dict]:
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def markdown_table(text: str, header: str) -> list[list[str]]:
    """The body cells of the table whose header line starts with `header`."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    body = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        body.append([cell.strip() for cell in line.strip("|").split("|")])
    return body


@pytest.fixture(scope="module")
def meshes():
    """The quick run's meshes, built again from their definitions: {key: Mesh}."""
    built, _ = compare.build_meshes(quick=True)
    return {m.key: m for m in built}


def test_rows_follow_from_the_meshes_and_the_frames(report, meshes):
    out, _ = report
    rows = read_rows(out)
    assert {r["mesh"] for r in rows} == set(meshes)
    for r in rows:
        mesh = meshes[r["mesh"]]
        assert int(r["vertices"]) == len(mesh.vertices) and int(r["faces"]) == len(mesh.faces)
        assert float(r["time_s"]) == round(int(r["frame"]) / (QUICK_FRAMES - 1), 4)
        assert 0 < int(r["mapped"]) <= len(mesh.vertices)
    # The rest mesh's own self-intersections: one count per mesh, whatever the case.
    for key in meshes:
        assert len({r["rest_self_intersections"] for r in rows if r["mesh"] == key}) == 1
    # A binding is made once per case: its mapped count does not change over the frames; the
    # earlier method binds once for all alphas.
    cases: dict[tuple, set] = {}
    for r in rows:
        method = "earlier" if r["method"].startswith("earlier") else r["method"]
        cases.setdefault((r["mesh"], r["motion"], r["region"], method), set()).add(r["mapped"])
    assert all(len(counts) == 1 for counts in cases.values()), cases


def test_the_bind_pose_gives_the_rest_mesh_back(report, meshes):
    """Frame 0 is the bind pose. The exact hit returns every vertex (rest error at most 1e-5 of
    the mesh's size, no inverted face, no volume change); the parallel mode moves by
    S'(u, v) - S(u, v), exactly 0 with either hit; the paper's triangle hits (refine=False)
    are off the ray, so the central modes move the mesh at the bind pose."""
    out, _ = report
    frame0 = [r for r in read_rows(out) if r["frame"] == "0" and r["method"].startswith("new")]
    assert {r["region"] for r in frame0} == {"reduced", "enlarged", "parallel"}
    for r in frame0:
        size = float(np.ptp(meshes[r["mesh"]].vertices, axis=0).max())
        moved = float(r["max_displacement_mm"])
        case = (r["mesh"], r["region"], r["method"])
        if r["region"] == "parallel":
            assert moved == 0.0 and float(r["stretch_max"]) == 0.0, case
        elif r["method"] == "new exact":
            assert moved <= 1e-5 * size, case
        else:
            assert moved > 1e-3 * size, case
        if r["method"] == "new exact":
            assert int(r["inverted_faces"]) == 0, case
            # No edge changes length by more than twice the largest displacement.
            mesh = meshes[r["mesh"]]
            v = mesh.vertices.astype(np.float64)
            edges = np.concatenate([mesh.faces[:, [0, 1]], mesh.faces[:, [1, 2]],
                                    mesh.faces[:, [2, 0]]])
            shortest = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).min()
            assert float(r["stretch_max"]) <= 2.0 * moved / shortest + 1e-12, case
            if r["volume_change"]:
                assert abs(float(r["volume_change"])) <= 1e-6, case


def test_summary_tables_are_the_csv_maxima_and_sums(report, meshes):
    out, _ = report
    rows = read_rows(out)
    text = (out / "summary.md").read_text()
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["mesh"], r["motion"], r["region"], r["method"]), []).append(r)

    def fmt(x):
        return "n/a" if x is None else f"{x:.3f}"

    maxima = markdown_table(text, "| mesh | motion | region | method | inverted |")
    assert len(maxima) == len(groups)
    expected_max = {}
    for mesh, motion, region, method, inverted, si, stretch, volume, jump in maxima:
        rs = groups[(mesh, motion, region, method)]
        volumes = [abs(float(r["volume_change"])) for r in rs if r["volume_change"]]
        expected_max[(mesh, motion, region, method)] = (
            max(int(r["inverted_faces"]) for r in rs),
            max(int(r["extra_self_intersections"]) for r in rs))
        assert (int(inverted), int(si)) == expected_max[(mesh, motion, region, method)]
        assert stretch == fmt(max(float(r["stretch_max"]) for r in rs))
        assert volume == fmt(max(volumes) if volumes else None)
        assert jump == fmt(max(float(r["border_jump"]) for r in rs))

    for key, paper_count, rest_si in ((m[0], m[2], m[5])
                                      for m in markdown_table(text, "| mesh | vertices | paper")):
        mesh = meshes[key]
        assert paper_count == str(mesh.target)
        assert rest_si == next(r["rest_self_intersections"] for r in rows if r["mesh"] == key)

    totals = markdown_table(text, "| method | cases | sum of max si+ |")
    assert [t[0] for t in totals] == list(compare.METHODS)
    for method, cases, sum_si, with_si, sum_inverted, with_inverted, bind_si in totals:
        mine = {k: v for k, v in expected_max.items() if k[3] == method}
        at_bind = [int(r["extra_self_intersections"]) for k, rs in groups.items()
                   if k[3] == method for r in rs if r["frame"] == "0"]
        assert int(cases) == len(mine) == 6                  # 2 meshes x 3 motions
        assert int(sum_si) == sum(si for _, si in mine.values())
        assert int(with_si) == sum(1 for _, si in mine.values() if si > 0)
        assert int(sum_inverted) == sum(inv for inv, _ in mine.values())
        assert int(with_inverted) == sum(1 for inv, _ in mine.values() if inv > 0)
        assert int(bind_si) == sum(at_bind)


def test_table1_counts_are_the_meshes(report, meshes):
    out, _ = report
    ours = json.loads((out / "table1.json").read_text())
    assert set(ours) == set(meshes) & set(compare.PAPER_TABLE1)
    rows = {r[0]: r for r in markdown_table((out / "table1.md").read_text(), "| model |")}
    for key, figures in ours.items():
        title, paper_vertices = compare.PAPER_TABLE1[key][:2]
        assert figures["vertices"] == len(meshes[key].vertices)
        assert 0 < figures["mapped"] <= figures["vertices"]
        assert rows[title][1] == f"{paper_vertices} / {figures['vertices']}"
        for name in ("map_s", "deform_s", "fit_s"):
            assert figures[name] > 0.0, name
