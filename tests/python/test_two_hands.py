"""Two hands on one mesh (handsculpt.two_hands, hs.blend_weights, hs.combine_offsets): a sphere held
between a left and a right palm facing each other, each hand with its own projection centre.

Oracles: one-hand deformations (hs.deform) of the same bindings, closed-form rigid motions of the
hands, and the mesh's own rest positions."""

from __future__ import annotations

import numpy as np
import pytest

import handsculpt as hs
from handsculpt.hand import HandModel, gesture_angles
from handsculpt.quality import border_jump, inverted_faces, region_jump
from handsculpt.two_hands import TwoHandBinding

BORDER_MM = 15.0
GAP_MM = 170.0           # between the two wrists' planes, along z
RADIUS_MM = 40.0
CENTER_BEYOND_MM = 400.0  # each P_c: this far in front of its palm, past the sphere
# The rest pose's tolerance, as the one-hand rest test's: relative to the mesh's size.
REST_TOL = 1e-5


def _surface(grid5, border=BORDER_MM):
    grid7 = hs.extend_grid(grid5, border)
    return hs.HandSurface(grid7, *hs.chord_parameters(grid7))


def _grid(model: HandModel, gesture: str, gap=GAP_MM) -> np.ndarray:
    """The hand's grid in the world: the right palm faces +z from z = -GAP/2, the left (turned
    half a turn about y) faces -z from z = +GAP/2."""
    grid = model.grid(gesture_angles(gesture))
    if model.handedness == "left":
        return grid * np.array([-1.0, 1.0, -1.0]) + np.array([0.0, 0.0, gap / 2])
    return grid + np.array([0.0, 0.0, -gap / 2])


def _sphere(center, radius, rings=24, segments=48):
    theta = np.linspace(0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    body = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    v = np.vstack([[0, 1, 0], body, [0, -1, 0]]) * radius + center
    faces = []
    ring = lambda r, s: 1 + r * segments + s % segments  # noqa: E731
    for s in range(segments):
        faces.append([0, ring(0, s + 1), ring(0, s)])
        faces.append([len(v) - 1, ring(rings - 2, s), ring(rings - 2, s + 1)])
        for r in range(rings - 2):
            faces.append([ring(r, s), ring(r, s + 1), ring(r + 1, s + 1)])
            faces.append([ring(r, s), ring(r + 1, s + 1), ring(r + 1, s)])
    return v.astype(np.float32), np.array(faces)


class Scene:
    def __init__(self, border=BORDER_MM, gap=GAP_MM):
        self.border = border
        self.models = {"left": HandModel(handedness="left"), "right": HandModel()}
        self.grids = {h: _grid(m, "cup", gap) for h, m in self.models.items()}
        self.surfaces = {h: _surface(g, border) for h, g in self.grids.items()}
        self.centers, self.normals = {}, {}
        for h, s in self.surfaces.items():
            normal = np.asarray(s.palm_normal) * self.models[h].palm_sign
            self.normals[h] = normal
            self.centers[h] = np.asarray(s.palm_center) + CENTER_BEYOND_MM * normal
        middle = 0.5 * (np.asarray(self.surfaces["left"].palm_center)
                        + np.asarray(self.surfaces["right"].palm_center))
        self.vertices, self.faces = _sphere(middle, RADIUS_MM)
        self.projections = {h: hs.CentralProjection(c) for h, c in self.centers.items()}
        self.bindings = {h: hs.bind(self.vertices, self.surfaces[h], self.projections[h])
                         for h in self.models}

    def moved(self, shifts: dict) -> dict:
        """Surfaces refitted (with the bind parameters) to the hands moved by `shifts`."""
        out = {}
        for h, s in self.surfaces.items():
            grid7 = hs.extend_grid(self.grids[h] + np.asarray(shifts.get(h, (0, 0, 0))),
                                   self.border)
            moved = hs.HandSurface(grid7, s.params_u, s.params_v)
            out[h] = moved
        return out


@pytest.fixture(scope="module")
def scene():
    return Scene()


def test_both_hands_map_most_of_the_sphere(scene):
    mapped = {h: b.to_arrays()["mapped"].astype(bool) for h, b in scene.bindings.items()}
    both = mapped["left"] & mapped["right"]
    assert both.mean() > 0.5
    assert (mapped["left"] & ~mapped["right"]).any() or (mapped["right"] & ~mapped["left"]).any()


def test_the_palms_face_each_other(scene):
    assert float(np.dot(scene.normals["left"], scene.normals["right"])) < -0.9
    towards = np.asarray(scene.surfaces["left"].palm_center) - scene.surfaces["right"].palm_center
    assert float(np.dot(scene.normals["right"], towards)) > 0


@pytest.mark.parametrize("rule", ["distance", "border", "sum"])
def test_rest_pose_is_exact_with_both_hands_bound(scene, rule):
    pair = TwoHandBinding(scene.bindings, rule)
    out = pair.deform(scene.vertices, scene.surfaces, scene.projections)
    size = float(np.ptp(scene.vertices, axis=0).max())
    assert np.abs(out - scene.vertices).max() <= REST_TOL * size
    offsets = pair.deform(scene.vertices, scene.surfaces, scene.projections, offsets=True)
    assert np.abs(offsets).max() <= REST_TOL * size


def test_weights_partition_unity_and_one_hand_regions_take_it_whole(scene):
    gamma = hs.blend_weights(scene.bindings["left"], scene.bindings["right"])
    assert gamma.shape == (2, len(scene.vertices)) and gamma.dtype == np.float32
    arrays = {h: b.to_arrays() for h, b in scene.bindings.items()}
    moving = {h: arrays[h]["mapped"].astype(bool) & (arrays[h]["weight"] > 0) for h in arrays}
    either = moving["left"] | moving["right"]
    np.testing.assert_allclose(gamma.sum(axis=0)[either], 1.0, atol=1e-6)
    assert (gamma[:, ~either] == 0).all()
    only_left = moving["left"] & ~moving["right"]
    assert (gamma[0, only_left] == 1).all() and (gamma[1, only_left] == 0).all()


def test_a_vertex_one_hand_alone_maps_follows_it_exactly(scene):
    pair = TwoHandBinding(scene.bindings)
    surfaces = scene.moved({"left": (4.0, -6.0, -9.0), "right": (-3.0, 5.0, 7.0)})
    both = pair.deform(scene.vertices, surfaces, scene.projections, offsets=True)
    alone = {h: hs.deform(scene.bindings[h], scene.vertices, surfaces[h], scene.projections[h],
                          offsets=True) for h in pair.hands}
    gamma = pair.weights
    checked = 0
    for h, other in (("left", "right"), ("right", "left")):
        only = (gamma[h] == 1) & (gamma[other] == 0)
        checked += int(only.sum())
        np.testing.assert_array_equal(both[only], alone[h][only])
    assert checked > 0


def test_one_hand_binding_is_exactly_hs_deform(scene):
    single = TwoHandBinding({"right": scene.bindings["right"]})
    surfaces = scene.moved({"right": (0.0, 0.0, 12.0)})
    np.testing.assert_array_equal(
        single.deform(scene.vertices, surfaces, scene.projections),
        hs.deform(scene.bindings["right"], scene.vertices, surfaces["right"],
                  scene.projections["right"]))


def test_moving_only_the_left_hand_moves_only_what_it_maps(scene):
    pair = TwoHandBinding(scene.bindings)
    surfaces = scene.moved({"left": (0.0, 0.0, -15.0)})
    offsets = pair.deform(scene.vertices, surfaces, scene.projections, offsets=True)
    size = float(np.ptp(scene.vertices, axis=0).max())
    untouched = pair.weights["left"] == 0
    assert untouched.any()
    assert np.abs(offsets[untouched]).max() <= REST_TOL * size   # the right hand's rest residual
    touched = np.linalg.norm(offsets, axis=1) > 1.0
    assert touched.any() and (pair.weights["left"][touched] > 0).all()


def _axis(scene, near_mm=10.0):
    """The unit line from the right palm centre to the left, and which rest vertices lie within
    near_mm of it."""
    a = np.asarray(scene.surfaces["right"].palm_center)
    axis = np.asarray(scene.surfaces["left"].palm_center) - a
    axis /= np.linalg.norm(axis)
    rel = scene.vertices - a
    return axis, np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1) < near_mm


def _width(vertices, scene):
    """The sphere's width between the palms: the span, along the line joining the palm centres,
    of the rest vertices near that line (taken at their positions in `vertices`)."""
    axis, near = _axis(scene)
    along = vertices[near] @ axis
    return float(along.max() - along.min())


def test_a_squeeze_between_the_palms_narrows_the_sphere(scene):
    """Both palms 15 mm towards each other. The distance rule interpolates the two pushes
    linearly between the palms: a vertex d_near from one palm and d_far from the other moves
    15 (d_far - d_near) / (d_far + d_near) mm towards the far palm, so the sphere's two poles
    close in by that much each (the closed form, from the bindings' own distances).
    Averaging (border) or adding (sum) the offsets cancels the two pushes out."""
    push = 15.0
    surfaces = scene.moved({h: push * scene.normals[h] for h in scene.models})
    rest_width = _width(scene.vertices, scene)
    widths = {}
    for rule in ("distance", "border", "sum"):
        out = TwoHandBinding(scene.bindings, rule).deform(scene.vertices, surfaces,
                                                          scene.projections)
        widths[rule] = _width(out, scene)
    d = {h: np.abs(b.to_arrays()["distance"]) for h, b in scene.bindings.items()}
    axis, near_axis = _axis(scene)
    along = np.where(near_axis, scene.vertices @ axis, np.nan)
    expected = 0.0
    for pole, near, far in ((np.nanargmax(along), "left", "right"),
                            (np.nanargmin(along), "right", "left")):
        expected += push * (d[far][pole] - d[near][pole]) / (d[far][pole] + d[near][pole])
    assert expected > 10.0
    assert rest_width - widths["distance"] == pytest.approx(expected, abs=0.5)
    for rule in ("border", "sum"):
        assert abs(widths[rule] - rest_width) < 0.1 * expected


def test_two_hands_carrying_alike_move_the_sphere_once(scene):
    """Both hands 10 mm along +y: under the distance rule a vertex both hands map fully moves by
    their common motion's size (no more); under the sum rule by about twice that."""
    shift = np.array([0.0, 10.0, 0.0])
    surfaces = scene.moved({"left": shift, "right": shift})
    arrays = {h: b.to_arrays() for h, b in scene.bindings.items()}
    full = np.ones(len(scene.vertices), bool)
    for a in arrays.values():
        full &= a["mapped"].astype(bool) & (a["weight"] == 1)
    assert full.any()
    moved = {}
    for rule in ("distance", "sum"):
        off = TwoHandBinding(scene.bindings, rule).deform(scene.vertices, surfaces,
                                                          scene.projections, offsets=True)
        moved[rule] = np.linalg.norm(off[full], axis=1)
    alone = np.linalg.norm(hs.deform(scene.bindings["right"], scene.vertices, surfaces["right"],
                                     scene.projections["right"], offsets=True)[full], axis=1)
    # Each hand alone moves a vertex by its central projection's scaling of 10 mm: the distance
    # rule keeps the vertex within what the two hands give it apart, the sum adds them.
    left = np.linalg.norm(hs.deform(scene.bindings["left"], scene.vertices, surfaces["left"],
                                    scene.projections["left"], offsets=True)[full], axis=1)
    assert (moved["distance"] <= np.maximum(alone, left) + 1e-3).all()
    assert np.median(moved["sum"]) > 1.6 * np.median(moved["distance"])


LAYOUTS = [(border, gap) for border in (15.0, 20.0, 25.0) for gap in (150.0, 170.0, 190.0)]


def _seam(border, gap, rule):
    """(largest jump across edges both hands move, the one-hand border-ring jump, inverted faces
    of the two hands, inverted faces of the hands alone) for a 12 mm squeeze."""
    scene = Scene(border, gap)
    surfaces = scene.moved({h: 12.0 * scene.normals[h] for h in scene.models})
    out = TwoHandBinding(scene.bindings, rule).deform(scene.vertices, surfaces, scene.projections)
    arrays = {h: b.to_arrays() for h, b in scene.bindings.items()}
    both = np.logical_and.reduce([a["mapped"].astype(bool) & (a["weight"] > 0)
                                  for a in arrays.values()])
    ring, folded = 0.0, 0
    for h in scene.models:
        one = hs.deform(scene.bindings[h], scene.vertices, surfaces[h], scene.projections[h])
        ring = max(ring, border_jump(scene.vertices, one, scene.faces, arrays[h]["weight"]))
        folded += inverted_faces(scene.vertices, one, scene.faces)
    return (region_jump(scene.vertices, out, scene.faces, both), ring,
            inverted_faces(scene.vertices, out, scene.faces), folded)


@pytest.mark.parametrize("border, gap", LAYOUTS)
def test_no_seam_where_the_influence_changes(border, gap):
    """Where both hands move the vertices (both ends of an edge), only the blend weights change
    from vertex to vertex: the largest displacement jump there stays below the one-hand
    deformations' jump at their border rings, for the same squeeze, in nine layouts; and the two
    hands fold no face the one-hand deformations do not."""
    jump, ring, inverted, folded = _seam(border, gap, "distance")
    assert 0 < jump < ring
    assert inverted <= folded


def test_the_seam_measure_tells_the_rules_apart():
    """The border rule (an average) exceeds the one-hand border-ring jump in some of the same
    layouts (4 of the 9 when measured): the measure is not met by every blend."""
    exceeded = sum(jump > ring for jump, ring, _, _ in (_seam(b, g, "border") for b, g in LAYOUTS))
    assert exceeded >= 2


def test_bad_inputs_are_named(scene):
    with pytest.raises(ValueError, match="unknown hand 'middle'"):
        TwoHandBinding({"middle": scene.bindings["left"]})
    with pytest.raises(ValueError, match="rule"):
        TwoHandBinding(scene.bindings, "max")
    with pytest.raises(ValueError, match="no entry for the bound hand 'right'"):
        TwoHandBinding(scene.bindings).deform(scene.vertices, {"left": scene.surfaces["left"]},
                                              scene.projections)
    small = hs.bind(scene.vertices[:10], scene.surfaces["left"], scene.projections["left"])
    with pytest.raises(ValueError, match="vertices"):
        TwoHandBinding({"left": small, "right": scene.bindings["right"]})
    with pytest.raises(ValueError, match="'left' has .* vertices, 'right' 10"):
        TwoHandBinding({"left": scene.bindings["left"], "right": small})
    with pytest.raises(ValueError, match="rule"):
        hs.blend_weights(small, small, "nearest")
    off = np.zeros((4, 3), np.float32)
    with pytest.raises(ValueError, match=r"weights: row 1, vertex 2 is"):
        w = np.full((2, 4), 0.5, np.float32)
        w[1, 2] = np.nan
        hs.combine_offsets([off, off], w)
    with pytest.raises(ValueError, match=r"offsets\[1\]: has 3 rows"):
        hs.combine_offsets([off, off[:3]], np.zeros((2, 4), np.float32))
    bad = off.copy()
    bad[3, 1] = np.inf
    with pytest.raises(ValueError, match="row 3 is not finite"):
        hs.combine_offsets([off, bad], np.ones((2, 4), np.float32))
