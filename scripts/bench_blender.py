"""HandSculpt against what a Blender user would pick instead, inside real Blender (bpy).

On the same meshes: our bind against Surface Deform's bind (its target a 7x7 grid mesh shaped
like the hand), and one end-to-end frame (glove sample -> grid -> fit -> deform -> attribute
write -> depsgraph evaluation) against Surface Deform's and a Lattice modifier's evaluation
after their target moves; and the same frame beside the Geometry Nodes floor: a minimal modifier
(Named Attribute -> Set Position Offset) on the same mesh, fed a precomputed offset array with
foreach_set each frame, the frames of the two alternating. scripts/bench.py prints these rows in
its table.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

import handsculpt as hs
from handsculpt import sample
from handsculpt.devices.simulated import SimulatedGlove
from handsculpt.hand import Calibration, HandModel

MM = 0.001  # scene units (metres) per hand millimetre: the anchor's scale


def _mesh_object(bpy, name, vertices, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _grid_faces():
    """The paper's 6x6x2 triangles over the 7x7 grid (quads of a curled hand are non-planar and
    concave, which Surface Deform refuses to bind to)."""
    idx = np.arange(49).reshape(7, 7)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    return np.vstack([np.column_stack([a.ravel(), b.ravel(), c.ravel()]),
                      np.column_stack([a.ravel(), c.ravel(), d.ravel()])])


def _quad_object(bpy, name, points):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(points.tolist(), [], _grid_faces().tolist())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _only_visible(objects, *visible):
    for obj in objects:
        obj.hide_viewport = obj not in visible


def _floor_object(bpy, name, vertices, faces):
    """The Geometry Nodes floor: the same mesh under a minimal modifier, Named Attribute
    "offset" (FLOAT_VECTOR) -> Set Position Offset. Returns the object and its attribute."""
    obj = _mesh_object(bpy, name, vertices, faces)
    group = bpy.data.node_groups.new(name, "GeometryNodeTree")
    group.interface.new_socket(name="Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    group.interface.new_socket(name="Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    group_in = group.nodes.new("NodeGroupInput")
    group_out = group.nodes.new("NodeGroupOutput")
    attribute = group.nodes.new("GeometryNodeInputNamedAttribute")
    attribute.data_type = "FLOAT_VECTOR"
    attribute.inputs["Name"].default_value = "offset"
    set_position = group.nodes.new("GeometryNodeSetPosition")
    vector = next(s for s in attribute.outputs if s.name == "Attribute" and s.type == "VECTOR")
    group.links.new(group_in.outputs[0], set_position.inputs["Geometry"])
    group.links.new(vector, set_position.inputs["Offset"])
    group.links.new(set_position.outputs["Geometry"], group_out.inputs[0])
    obj.modifiers.new("floor", "NODES").node_group = group
    return obj, obj.data.attributes.new("offset", "FLOAT_VECTOR", "POINT")


def _evaluate(bpy, obj):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    depsgraph.update()
    # Reading the evaluated mesh makes sure the modifier stack really ran.
    return obj.evaluated_get(depsgraph).data.vertices[0].co[0]


def _our_frame(bpy, hsb, ours, anchor, grid5) -> None:
    """One frame of ours after the grid: fit, deform, attribute write, depsgraph evaluation."""
    hsb.deform_object(ours, anchor, grid5)
    _evaluate(bpy, ours)


@dataclasses.dataclass
class _HandScene:
    """A fresh scene: the anchor (scene units per hand mm: MM), the glove's poses and a UV
    sphere of about n vertices 60 mm in front of the palm of the first."""

    anchor: object
    model: HandModel
    calibration: Calibration
    glove: SimulatedGlove
    grid_of: list
    settings: object
    center: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray

    @classmethod
    def make(cls, bpy, hsb, n: int) -> _HandScene:
        model, calibration = HandModel(), Calibration.default(22)
        glove = SimulatedGlove(sequence=[("flat", 1.0), ("grasp", 1.0)], loop=True)
        poses = [calibration.angles(glove.raw_at(t))
                 for t in np.linspace(0.0, 2.0, 8, endpoint=False)]
        grid_of = [model.grid(a) for a in poses]
        settings = hsb.BindSettings(border_mm=20.0, center_distance_mm=250.0)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        hsb.clear_cache()
        anchor = hsb.ensure_anchor()
        anchor.scale = (MM, MM, MM)
        bpy.context.view_layer.update()
        surface = hs.HandSurface(hs.extend_grid(grid_of[0], settings.border_mm))
        center = surface.palm_center + model.palm_sign * 60.0 * surface.palm_normal
        vertices, faces = sample.uv_sphere(n, center * MM, 55.0 * MM)
        return cls(anchor, model, calibration, glove, grid_of, settings, center, vertices, faces)

    def bind(self, bpy, hsb, obj) -> None:
        hsb.bind_object(obj, self.anchor, self.grid_of[0], self.settings,
                        palm_sign=self.model.palm_sign)
        _evaluate(bpy, obj)


def frame_time(n: int = 100_000, rounds: int = 40) -> float:
    """Median seconds of our frame end to end (glove record -> grid -> fit -> deform ->
    attribute write -> depsgraph evaluation) on a UV sphere of about n vertices alone in its
    scene, over `rounds` frames after one to warm up: the frame bench-ab compares builds by."""
    import bpy

    import handsculpt.blender as hsb

    scene = _HandScene.make(bpy, hsb, n)
    ours = _mesh_object(bpy, "ours", scene.vertices, scene.faces)
    scene.bind(bpy, hsb, ours)
    records = [scene.glove.raw_at(0.05 * k) for k in range(rounds + 1)]
    times = []
    for record in records:
        start = time.perf_counter()
        _our_frame(bpy, hsb, ours, scene.anchor,
                   scene.model.grid(scene.calibration.angles(record)))
        times.append(time.perf_counter() - start)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return float(np.median(times[1:]))


def _ours_against_floor(bpy, hsb, ours, anchor, floor, attr, frame_grid, rounds):
    """Median frame times (ours end to end, the floor), one frame of each per round, which one
    goes first alternating, so that the machine's noise hits both alike. The floor writes a
    precomputed offset array (ours from the first grid) with foreach_set, tags its mesh as ours
    is tagged, then the same _evaluate."""
    from handsculpt.blender._common import tag_mesh

    offsets = hsb.deform_object(ours, anchor, frame_grid(0)).reshape(-1).copy()
    _evaluate(bpy, ours)

    def ours_frame(k):
        _our_frame(bpy, hsb, ours, anchor, frame_grid(k))

    def floor_frame(_k):
        attr.data.foreach_set("vector", offsets)
        tag_mesh(floor.data)
        _evaluate(bpy, floor)

    times = {ours_frame: [], floor_frame: []}
    for k in range(rounds):
        for frame in (ours_frame, floor_frame) if k % 2 == 0 else (floor_frame, ours_frame):
            start = time.perf_counter()
            frame(k)
            times[frame].append(time.perf_counter() - start)
    return float(np.median(times[ours_frame])), float(np.median(times[floor_frame]))


def rows(sizes=(100_000, 1_000_000), frames=20, fmt=str):
    """Rows for scripts/bench.py's table: (stage, vertices, paper, target, HandSculpt, note,
    comparison)."""
    import bpy

    import handsculpt.blender as hsb

    out = []
    for n in sizes:
        scene = _HandScene.make(bpy, hsb, n)
        anchor, model, calibration, glove = scene.anchor, scene.model, scene.calibration, \
            scene.glove
        grid_of, center, vertices, faces = scene.grid_of, scene.center, scene.vertices, \
            scene.faces
        n = len(vertices)
        ours = _mesh_object(bpy, "ours", vertices, faces)
        surf_obj = _mesh_object(bpy, "surface_deform", vertices, faces)
        lat_obj = _mesh_object(bpy, "lattice", vertices, faces)
        floor, floor_attr = _floor_object(bpy, "floor", vertices, faces)
        objects = [ours, surf_obj, lat_obj, floor]

        # Bind: ours, and Surface Deform's onto a 7x7 mesh of the hand grid (scene units).
        _only_visible(objects, ours)
        start = time.perf_counter()
        scene.bind(bpy, hsb, ours)
        t_bind = time.perf_counter() - start

        target = _quad_object(bpy, "hand_target", hs.extend_grid(grid_of[0], 20.0).reshape(-1, 3) * MM)
        mod = surf_obj.modifiers.new("SurfaceDeform", "SURFACE_DEFORM")
        mod.target = target
        _only_visible(objects, surf_obj)
        start = time.perf_counter()
        with bpy.context.temp_override(object=surf_obj, active_object=surf_obj):
            bpy.ops.object.surfacedeform_bind(modifier=mod.name)
        _evaluate(bpy, surf_obj)
        t_sd_bind = time.perf_counter() - start
        if not mod.is_bound:
            raise RuntimeError("Surface Deform did not bind; its timings would mean nothing")

        # Frames: ours end to end, alternating with the Geometry Nodes floor; Surface Deform
        # and Lattice after their target moves.
        # The glove's records are made before the clock starts (a real glove delivers them);
        # the frame starts from a record: record -> angles -> grid -> ...
        _only_visible(objects, ours, floor)
        rounds = 10 * frames if n <= 100_000 else 4 * frames   # the floor ratio: many rounds
        records = [glove.raw_at(0.05 * k) for k in range(rounds)]
        t_ours, t_floor = _ours_against_floor(
            bpy, hsb, ours, anchor, floor, floor_attr,
            lambda k: model.grid(calibration.angles(records[k])), rounds)

        _only_visible(objects, surf_obj)
        times = []
        for k in range(frames):
            points = hs.extend_grid(grid_of[k % len(grid_of)], 20.0).reshape(-1) * MM
            start = time.perf_counter()
            target.data.vertices.foreach_set("co", points.astype(np.float32))
            target.data.update()
            _evaluate(bpy, surf_obj)
            times.append(time.perf_counter() - start)
        t_sd = float(np.median(times))

        lattice = bpy.data.lattices.new("hand_lattice")
        lattice.points_u, lattice.points_v, lattice.points_w = 7, 7, 2
        lat = bpy.data.objects.new("hand_lattice", lattice)
        bpy.context.scene.collection.objects.link(lat)
        lat.location = center * MM
        lat.scale = (0.2, 0.25, 0.15)
        lmod = lat_obj.modifiers.new("Lattice", "LATTICE")
        lmod.object = lat
        rest = np.empty(len(lattice.points) * 3, np.float32)
        lattice.points.foreach_get("co", rest)
        _only_visible(objects, lat_obj)
        _evaluate(bpy, lat_obj)
        rng = np.random.default_rng(0)
        times = []
        for k in range(frames):
            moved = rest + rng.normal(scale=0.02, size=rest.shape).astype(np.float32)
            start = time.perf_counter()
            lattice.points.foreach_set("co_deform", moved)
            lat.data.update_tag()
            _evaluate(bpy, lat_obj)
            times.append(time.perf_counter() - start)
        t_lat = float(np.median(times))

        blender = f"Blender {bpy.app.version_string.split()[0]}"
        target_frame = "≥ 90 updates/s" if n <= 100_000 else "faster than Surface Deform"
        floor_target = 1.8 if n <= 100_000 else 1.3
        out += [
            (f"{blender} bind, {n:,} vertices", f"{n:,}", "", "", fmt(t_bind),
             f"Surface Deform bind: {fmt(t_sd_bind)}", f"{t_sd_bind / t_bind:.1f}x faster"),
            (f"{blender} frame end to end, {n:,} vertices", f"{n:,}", "", target_frame,
             f"{fmt(t_ours)} = {1.0 / t_ours:.0f} updates/s",
             f"Surface Deform: {fmt(t_sd)}, Lattice: {fmt(t_lat)}",
             f"{t_sd / t_ours:.1f}x vs Surface Deform, {t_lat / t_ours:.1f}x vs Lattice"),
            (f"{blender} frame against the Geometry Nodes floor, {n:,} vertices", f"{n:,}", "",
             f"≤ {floor_target:.1f}x the floor", fmt(t_ours),
             f"floor (Named Attribute → Set Position, foreach_set): {fmt(t_floor)}",
             f"{t_ours / t_floor:.2f}x the floor"),
        ]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return out


if __name__ == "__main__":
    import argparse
    import json

    from bench_common import fmt_time

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args()
    table = rows(args.sizes, fmt=fmt_time)
    if args.json:
        print(json.dumps(table))
    else:
        for row in table:
            print(" | ".join(row))
