"""The two-hand comparison (handsculpt.paper.compare_hands) in quick mode: files, rows, and the
figures the geometry fixes (a squeeze narrows under "distance", w/|d|, by the parallel-palms closed form,
more under the candidate w/d^2 and not under "border"; a carry moves the fully shared vertices
once under "distance", twice under "sum"), the candidate's weights against numpy, the mapping
edge on a strip, plus its scene (handsculpt.paper.two_palms: the placement, the width measure)
against closed forms."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

import handsculpt as hs
from handsculpt.hand import HandModel, gesture_angles
from handsculpt.paper import compare, two_palms
from handsculpt.paper import compare_hands as ch
from handsculpt.two_hands import HANDS, RULES, TwoHandBinding

QUICK_FRAMES = 4                                  # compare_hands.run's frames in quick mode
QUICK_MESHES = ("button", "teapot-low")           # compare.build_meshes(quick=True)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare-hands")
    stream = io.StringIO()
    result = ch.run(out, quick=True, stream=stream)
    with open(out / "results.csv", newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        columns, rows = reader.fieldnames, list(reader)
    return out, result, columns, rows, stream.getvalue()


def _rows(rows, **match):
    return [r for r in rows if all(r[k] == v for k, v in match.items())]


def test_the_csv_has_every_mesh_motion_rule_and_frame(report):
    _, _, columns, rows, _ = report
    assert columns == ch.CSV_COLUMNS
    assert {r["mesh"] for r in rows} == set(QUICK_MESHES)
    for mesh in QUICK_MESHES:
        for motion in ch.MOTIONS:
            for rule in ch.COMPARED:
                frames = sorted(int(r["frame"]) for r in _rows(rows, mesh=mesh, motion=motion,
                                                               rule=rule))
                assert frames == list(range(QUICK_FRAMES)), (mesh, motion, rule)
    assert set(RULES) < set(ch.COMPARED)
    assert len(rows) == len(QUICK_MESHES) * len(ch.MOTIONS) * len(ch.COMPARED) * QUICK_FRAMES
    for r in rows:
        assert int(r["extra_self_intersections"]) == (int(r["self_intersections"])
                                                      - int(r["rest_self_intersections"]))
        assert float(r["stretch_max"]) >= float(r["stretch_mean"]) >= 0.0
        assert float(r["both_jump"]) >= 0 and float(r["one_hand_ring_jump"]) > 0
        # The mapping edge holds the border ring: its one-hand jump is never the smaller.
        assert float(r["one_hand_edge_jump"]) >= float(r["one_hand_ring_jump"])
        assert min(float(r["edge_jump_left"]), float(r["edge_jump_right"])) >= 0
        assert (r["carry_ratio"] != "") == (r["motion"] == "carry" and r["frame"] != "0")


def test_every_rule_gives_the_rest_mesh_back_at_the_bind_pose(report):
    _, _, _, rows, _ = report
    for r in _rows(rows, frame="0"):
        assert float(r["max_displacement_mm"]) < 1e-3, r
        assert int(r["inverted_faces"]) == 0 and int(r["extra_self_intersections"]) == 0


def test_the_squeeze_narrows_under_distance_and_not_under_border(report):
    """Following each palm by gamma narrows the object; averaging or adding cancels the pushes.
    The inverse square follows the nearer palm harder: it narrows more (the closed form's
    aD / (a^2 + D^2 / 4) >= D / 2a for D <= 2a)."""
    _, _, _, rows, _ = report
    last = str(QUICK_FRAMES - 1)
    for mesh in QUICK_MESHES:
        narrowed = {}
        for rule in ch.COMPARED:
            first, end = (_rows(rows, mesh=mesh, motion="squeeze", rule=rule, frame=k)[0]
                          for k in ("0", last))
            approach = float(first["palm_gap_mm"]) - float(end["palm_gap_mm"])
            assert approach == pytest.approx(2 * ch.SQUEEZE_FRACTION * float(first["width_mm"]),
                                             rel=0.2)
            narrowed[rule] = (float(first["width_mm"]) - float(end["width_mm"])) / approach
        assert narrowed["distance"] > 0.3, (mesh, narrowed)
        assert narrowed[ch.CANDIDATE] > narrowed["distance"] + 0.1, (mesh, narrowed)
        assert abs(narrowed["border"]) < 0.05, (mesh, narrowed)
        assert abs(narrowed["sum"]) < 0.05, (mesh, narrowed)


def test_the_squeeze_of_the_teapot_follows_the_parallel_palms_closed_form(report):
    """Between parallel palms moving in by s each, gamma_h proportional to w / d^p moves a vertex
    d_near from one palm and d_far from the other s (d_far^p - d_near^p) / (d_far^p + d_near^p)
    towards the far palm (docs/two-hands.md): for p = 1 a linear interpolation. The width between
    the palms narrows by the two poles' moves, so the squeeze (narrowed / 2s) is the mean of that
    ratio over the two poles, from the bindings' own distances. The teapot's sides are nearly
    parallel to the palms; the fingers' closing adds a little."""
    _, result, _, _, _ = report
    mesh = next(m for m in result["meshes"] if m.key == "teapot-low")
    case = ch.HandsCase(mesh)
    rest = case.rest.astype(np.float64)
    palms = case.scene.palms
    axis = (palms["left"] - palms["right"]) / np.linalg.norm(palms["left"] - palms["right"])
    rel = rest - palms["right"]
    near = np.flatnonzero(np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1) < case.near)
    along = rel[near] @ axis
    poles = {"right": near[np.argmin(along)], "left": near[np.argmax(along)]}   # nearest palm
    d = {h: np.abs(b.to_arrays()["distance"].astype(np.float64)) for h, b in case.bindings.items()}
    squeeze = {s["rule"]: s["squeeze"] for s in result["summary"]
               if s["mesh"] == "teapot-low" and s["motion"] == "squeeze"}
    for rule, p in (("distance", 1), (ch.CANDIDATE, ch.CANDIDATE_POWER)):
        ratios = []
        for near_hand, far_hand in (("right", "left"), ("left", "right")):
            pole = poles[near_hand]
            dn, df = d[near_hand][pole] ** p, d[far_hand][pole] ** p
            assert 0 < dn < df
            ratios.append((df - dn) / (df + dn))
        assert squeeze[rule] == pytest.approx(np.mean(ratios), abs=0.02), rule
    # p = 1 and a centred object: the ratio is the object's depth over the gap, D / G.
    depth = float(np.ptp(rest[:, 2]))
    assert squeeze["distance"] == pytest.approx(depth / (depth + 2 * compare.GAP_MM), abs=0.03)


def test_the_carry_moves_the_fully_shared_vertices_once_under_distance_twice_under_sum(report):
    _, _, _, rows, _ = report
    for mesh in QUICK_MESHES:
        ratios = {rule: [float(r["carry_ratio"]) for r in _rows(rows, mesh=mesh, motion="carry",
                                                                rule=rule) if r["carry_ratio"]]
                  for rule in ch.COMPARED}
        for rule, expected in (("distance", 1.0), ("border", 1.0), (ch.CANDIDATE, 1.0),
                               ("sum", 2.0)):
            assert len(ratios[rule]) == QUICK_FRAMES - 1
            np.testing.assert_allclose(ratios[rule], expected, rtol=1e-3, err_msg=(mesh, rule))


def test_summary_and_verdict(report):
    out, result, _, _, printed = report
    text = (out / "summary.md").read_text(encoding="utf-8")
    for mesh in QUICK_MESHES:
        for motion in ch.MOTIONS:
            for rule in ch.COMPARED:
                assert f"| {mesh} | {motion} | {rule} |" in text
    assert ch.SIDE_HEADER in text and set(ch.SIDE) == set(ch.COMPARED)
    for motion in ch.MOTIONS:                                  # the side-by-side table
        assert f"\n| {motion} | inverted faces | " in text
    assert "| squeeze | narrowed / palms' approach | " in text
    assert "| carry | moved / hands' motion | 1.000 | 1.000 | 1.000 | 2.000 | 1 |" in text
    # Border cancels the squeeze and sum carries twice: distance is the core's only rule left.
    assert 'Default to "distance"' in result["verdict"]
    assert result["verdict"] in text and "## Verdict" in printed
    figures = ch.rule_figures(result["summary"])
    assert ch.qualifies(figures["distance"])
    assert not ch.qualifies(figures["border"]) and not ch.qualifies(figures["sum"])


def test_the_offsets_path_is_two_hand_binding_deform():
    """run_case combines each hand's offsets itself: the same positions as TwoHandBinding."""
    case = ch.HandsCase(compare.make_button(300))
    surfaces, projections, _, _ = list(case.frames("squeeze", 3))[-1]
    offsets = [hs.deform(case.bindings[h], case.rest, surfaces[h], projections[h], offsets=True)
               for h in HANDS]
    for rule in RULES:
        pair = TwoHandBinding(case.bindings, rule)
        np.testing.assert_array_equal(
            hs.combine_offsets(offsets, case.gammas[rule], rest=case.rest),
            pair.deform(case.rest, surfaces, projections))


def test_facing_palms_put_the_palms_face_to_face():
    models = {"left": HandModel(handedness="left"), "right": HandModel()}
    gap = 90.0
    placed = two_palms.facing_palms(models, gap)
    flat = gesture_angles("flat")
    for hand, z in (("left", gap / 2), ("right", -gap / 2)):
        rotation = placed[hand].rotation
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)
        grid7 = hs.extend_grid(placed[hand].apply(models[hand].grid(flat)), compare.BORDER_MM)
        surface = hs.HandSurface(grid7, *hs.chord_parameters(grid7))
        np.testing.assert_allclose(surface.palm_center, [0.0, 0.0, z], atol=1e-9)
        normal = np.asarray(surface.palm_normal) * models[hand].palm_sign
        np.testing.assert_allclose(normal, [0.0, 0.0, -np.sign(z)], atol=1e-9)
        grid = placed[hand].apply(models[hand].grid(flat))
        assert (grid[:, -1].mean(0) - grid[:, 0].mean(0))[1] > 50.0   # fingers along +y
    with pytest.raises(ValueError, match="gap_mm"):
        two_palms.facing_palms(models, 0.0)
    with pytest.raises(ValueError, match="no hand model for 'right'"):
        two_palms.facing_palms({"left": models["left"]}, gap)


def test_width_between_closed_form():
    rng = np.random.default_rng(3)
    rest = rng.uniform(-20.0, 20.0, (400, 3))
    rest[:4] = [[0, 0, -30], [0, 0, 30], [1, 1, 0], [0, 0, 5]]
    a, b = np.array([0.0, 0.0, -50.0]), np.array([0.0, 0.0, 50.0])
    squashed = rest * [1.0, 1.0, 0.5]
    assert two_palms.width_between(rest, rest, a, b, 0.5) == pytest.approx(60.0)
    assert two_palms.width_between(rest, squashed, a, b, 0.5) == pytest.approx(30.0)
    moved = squashed + [5.0, -3.0, 7.0]
    assert two_palms.width_between(rest, moved, b, a, 0.5) == pytest.approx(30.0)
    assert np.isnan(two_palms.width_between(rest[4:] + [100.0, 0, 0], rest[4:], a, b, 0.5))


def test_the_candidate_weights_by_one_over_distance_squared_and_the_core_by_one_over_distance():
    """The candidate's gammas against w / d^2 normalised, computed here from the bindings' arrays;
    the core's "distance" against w / |d| the same way (and distance_weights with power 1)."""
    case = ch.HandsCase(compare.make_button(300))
    arrays = [case.bindings[h].to_arrays() for h in HANDS]
    w = [np.where(a["mapped"].astype(bool), a["weight"], 0.0).astype(np.float64) for a in arrays]
    d = [np.abs(a["distance"].astype(np.float64)) for a in arrays]
    both = (w[0] > 0) & (w[1] > 0)
    alone = (w[0] > 0) & ~(w[1] > 0)
    assert both.any() and (d[0][both] > 0).all() and (d[1][both] > 0).all()
    for rule, p in ((ch.CANDIDATE, 2), ("distance", 1)):
        gamma = case.gammas[rule]
        assert gamma.shape == (2, len(case.rest)) and gamma.dtype == np.float32
        k = [w[0] / d[0] ** p, w[1] / d[1] ** p]
        np.testing.assert_allclose(gamma[0, both], (k[0] / (k[0] + k[1]))[both], atol=1e-6,
                                   err_msg=rule)
        np.testing.assert_allclose(gamma[1, both], (k[1] / (k[0] + k[1]))[both], atol=1e-6,
                                   err_msg=rule)
        assert (gamma[0, alone] == 1).all() and (gamma[1, alone] == 0).all()
    np.testing.assert_allclose(ch.distance_weights(case.bindings["left"], case.bindings["right"],
                                                   1), case.gammas["distance"], atol=1e-6)
    # The exponents differ where it matters: off the middle the squares favour the nearer palm.
    off = both & (np.abs(d[0] - d[1]) > 5.0)
    nearer = np.where(d[0] < d[1], 0, 1)[off]
    g1, g2 = (case.gammas[r][:, off] for r in ("distance", ch.CANDIDATE))
    cols = np.arange(off.sum())
    assert (g2[nearer, cols] > g1[nearer, cols] + 0.01).all()


def test_the_mapping_edge_is_the_ring_and_both_sides_of_a_silhouette():
    """A strip of two rows of six vertices: the hand moves columns 0 to 2, column 1 in its ring
    (weight 0.5), column 2 fully (weight 1) beside column 3, which it does not move: the mapping
    edge is the ring (column 1) and both sides of the cut (columns 2 and 3)."""
    columns = 6
    faces = np.array([[c, c + 1, columns + c] for c in range(columns - 1)]
                     + [[c + 1, columns + c + 1, columns + c] for c in range(columns - 1)])
    col = np.tile(np.arange(columns), 2)
    moved = col <= 2
    weight = np.select([col == 1, moved], [0.5, 1.0], 0.0)
    edge = ch.mapping_edge(faces, moved, weight)
    np.testing.assert_array_equal(np.flatnonzero(edge), np.flatnonzero(np.isin(col, [1, 2, 3])))
    assert not ch.mapping_edge(faces, np.ones(2 * columns, bool), np.ones(2 * columns)).any()


def test_bad_arguments_are_named(tmp_path, capsys):
    with pytest.raises(ValueError, match="motion: expected one of squeeze"):
        two_palms.motion_poses("wave", 4, 10.0, 10.0)
    with pytest.raises(ValueError, match="would not lie past the other palm"):
        two_palms.TwoPalms(two_palms.CENTER_MM + 1.0)
    with pytest.raises(SystemExit):
        ch.main(["--out", str(tmp_path), "--frames", "1"])
    assert "--frames: expected at least 2, got 1" in capsys.readouterr().err
