"""handsculpt batch says when a result is empty, and reads mesh files in the axes they were written
in: real bpy, real OBJ / PLY files on disk, the command line in real processes.

The issue's case: a sphere placed in front of the palm, written as OBJ in Z-up coordinates (the
file's numbers are Blender's), maps nothing through the OBJ importer's default (a Y-up file:
Blender's (x, y, z) = the file's (x, -z, y)); with --up-axis Z --forward-axis Y the file's own
coordinates are kept, and it deforms exactly as the same sphere written as PLY."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import handsculpt as hs  # noqa: E402
from handsculpt import batch, sample  # noqa: E402
from handsculpt.batch.checks import (  # noqa: E402
    MIN_MAPPED_FRACTION, ZERO_DISPLACEMENT_MM, Displacement)
from handsculpt.batch.mesh import load_mesh, mesh_axes  # noqa: E402
from handsculpt.blender._common import read_positions  # noqa: E402
from handsculpt.devices.simulated import SimulatedGlove  # noqa: E402
from handsculpt.hand import HandModel  # noqa: E402
from handsculpt.logs import LogWriter, Replay  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402

MM = 0.001            # the default anchor: hand mm -> metres
PYTHONPATH = str(Path(hs.__file__).parent.parent)
DEADLINE_S = 120.0    # against a hung child only


def write_take(path: Path, still: bool = False) -> Path:
    """One second at 100 Hz of a hand going flat -> grasp; still: the flat pose's raw values in
    every sample (a hand that never leaves its bind pose)."""
    glove = SimulatedGlove(sequence=[("flat", 0.3), ("grasp", 0.7)], loop=False)
    with LogWriter(path, sensors=22, rate_hz=100.0) as writer:
        for t in np.arange(0.0, 1.0, 0.01):
            writer.write(float(t), glove.raw_at(0.0 if still else float(t)))
    return path


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """A plain OBJ (v and f lines) holding these coordinates as they are."""
    with open(path, "w", encoding="ascii") as f:
        f.write("# a sphere in Z-up coordinates\n")
        f.write("".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in vertices))
        f.write("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces))
    return path


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("empty")
    take = write_take(root / "take.hslog")
    still = write_take(root / "still.hslog", still=True)
    grid = Replay(take).grids_at([0.0])[0]
    surf = hs.HandSurface(hs.extend_grid(grid, 20.0))
    center = surf.palm_center + HandModel().palm_sign * 60.0 * surf.palm_normal
    vertices, faces = sample.uv_sphere(1500, center * MM, 45.0 * MM)
    vertices = vertices.astype(np.float32)
    obj = write_obj(root / "sphere.obj", vertices, faces)
    ply = root / "sphere.ply"
    write_ply(ply, vertices, faces)
    return {"root": root, "take": take, "still": still, "obj": obj, "ply": ply,
            "vertices": vertices, "faces": faces}


def cli(*args):
    env = dict(os.environ, PYTHONPATH=PYTHONPATH)
    return subprocess.run([sys.executable, "-m", "handsculpt", "batch", *map(str, args)],
                          env=env, cwd=Path(args[0]).parent, capture_output=True, text=True,
                          timeout=DEADLINE_S)


def world_positions(obj) -> np.ndarray:
    """The object's vertices in Blender's world coordinates (the OBJ importer turns a Y-up file
    by the object's rotation, keeping the file's numbers in the mesh)."""
    m = np.array(obj.matrix_world, dtype=np.float64)
    return read_positions(obj.data) @ m[:3, :3].T + m[:3, 3]


def largest_mm(pc2: Path, rest: np.ndarray) -> float:
    """The oracle: the largest |frame - rest| over the PC2's frames, in mm (default anchor)."""
    _, frames = batch.read_pc2(pc2)
    return float(np.linalg.norm(frames - rest, axis=2).max()) / MM


def checks(out: Path, name: str = "take") -> dict:
    return json.loads((out / f"{name}.json").read_text())["checks"]


# ---------------------------------------------------------------------------------------------
# Import axes: the vertex positions against the file's own coordinates


def test_obj_axes_against_the_files_coordinates(data):
    v = data["vertices"]
    obj = load_mesh(data["obj"])                                 # the importer's default
    np.testing.assert_allclose(world_positions(obj), v[:, [0, 2, 1]] * [1, -1, 1], atol=1e-7)
    assert str(mesh_axes(data["obj"])) == "up=Y forward=-Z (the OBJ importer's default)"
    obj = load_mesh(data["obj"], up_axis="Z", forward_axis="Y")  # the file's own coordinates
    np.testing.assert_allclose(world_positions(obj), v, atol=1e-9)
    # A negative axis: up -Z, forward Y turns the file over about Y: (x, y, z) -> (-x, y, -z).
    obj = load_mesh(data["obj"], up_axis="-Z", forward_axis="Y")
    np.testing.assert_allclose(world_positions(obj), v * [-1, 1, -1], atol=1e-7)
    obj = load_mesh(data["ply"])                                 # PLY: Z-up by default
    np.testing.assert_allclose(world_positions(obj), v, atol=1e-9)
    assert str(mesh_axes(data["ply"])) == "up=Z forward=Y (the PLY importer's default)"
    bpy.ops.wm.read_factory_settings(use_empty=True)


def test_axis_options_checked(data, tmp_path):
    with pytest.raises(ValueError, match="up_axis: expected one of X Y Z -X -Y -Z, got 'W'"):
        batch.BatchSettings(up_axis="W")
    with pytest.raises(ValueError, match=r"forward_axis: expected an axis other than the up "
                                         r"axis \(Z\), got -Z"):
        batch.BatchSettings(up_axis="Z", forward_axis="-Z")
    glb = tmp_path / "hand.glb"
    glb.write_bytes(b"glTF")
    proc = cli(data["take"], "--mesh", glb, "--out", tmp_path / "out", "--up-axis", "Z")
    assert proc.returncode == 2, proc.stderr
    assert "argument --up-axis: hand.glb: this importer takes no axis options (glTF is Y-up" \
        in proc.stderr
    assert not (tmp_path / "out").exists()
    proc = cli(data["take"], "--mesh", data["obj"], "--out", tmp_path / "out",
               "--up-axis", "y", "--forward-axis", "NEGATIVE_Y")
    assert proc.returncode == 2 and "argument --forward-axis: expected an axis other than the " \
        "up axis (Y), got -Y" in proc.stderr, proc.stderr
    blend = tmp_path / "empty.blend"
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    # One axis given, the importer's default for the other the same axis: OBJ's up is Y.
    proc = cli(data["take"], "--mesh", data["obj"], "--out", tmp_path / "out",
               "--forward-axis=-Y")
    assert proc.returncode == 2 and "argument --forward-axis: expected an axis other than " \
        "the up axis (Y, the OBJ importer's default), got -Y; give --up-axis too" \
        in proc.stderr, proc.stderr
    with pytest.raises(batch.BatchError, match=r"sphere.ply: up_axis: expected an axis other "
                                               r"than the forward axis \(Y, the PLY importer"):
        load_mesh(data["ply"], up_axis="-Y")
    with pytest.raises(batch.BatchError, match=r"empty.blend: this importer takes no axis "
                                                r"options \(a .blend is opened as it is"):
        load_mesh(blend, up_axis="Z")
    bpy.ops.wm.read_factory_settings(use_empty=True)


# ---------------------------------------------------------------------------------------------
# The case, from the command line


def test_zup_obj_maps_nothing_by_default_and_strict_fails(data, tmp_path):
    out = tmp_path / "default"
    proc = cli(data["take"], "--mesh", data["obj"], "--out", out)
    assert proc.returncode == 0, proc.stderr
    err = proc.stderr
    assert "warning: only 0 of 1,510 vertices (0.00%) map onto the hand (under 1%)" in err
    assert ("the mesh was imported with up=Y forward=-Z (the OBJ importer's default); a mesh "
            "written Z-up lands rotated: try --up-axis Z --forward-axis Y") in err
    assert "warning: the largest displacement over all frames is 0 mm" in err
    assert "take: mapped 0/1,510 (0.0%), largest displacement 0 mm; mesh axes up=Y " \
        "forward=-Z (the OBJ importer's default)" in err
    _, frames = batch.read_pc2(out / "take.pc2")
    assert largest_mm(out / "take.pc2", frames[0]) == 0.0              # nothing moved indeed
    figures = checks(out)
    assert figures["mapped"] == 0 and figures["vertices"] == 1510
    assert figures["largest_displacement_mm"] == 0.0 and len(figures["warnings"]) == 2
    assert figures["mesh_axes"] == "up=Y forward=-Z (the OBJ importer's default)"

    strict = cli(data["take"], "--mesh", data["obj"], "--out", tmp_path / "strict", "--strict")
    assert strict.returncode == 1, strict.stderr
    assert f"error: take: job take ({data['take']}, mesh {data['obj']}), --strict: only 0 of " \
        "1,510 vertices (0.00%) map" in strict.stderr
    assert "try --up-axis Z --forward-axis Y" in strict.stderr
    assert "1 of 1 jobs failed" in strict.stderr
    assert not (tmp_path / "strict" / "take.pc2").exists()              # nothing written


def test_zup_obj_with_its_axes_deforms_as_the_ply(data, tmp_path):
    axes = cli(data["take"], "--mesh", data["obj"], "--out", tmp_path / "obj", "--strict",
               "--up-axis", "Z", "--forward-axis", "Y")
    ply = cli(data["take"], "--mesh", data["ply"], "--out", tmp_path / "ply", "--strict")
    for proc in (axes, ply):
        assert proc.returncode == 0, proc.stderr
        assert "warning" not in proc.stderr, proc.stderr
    _, frames = batch.read_pc2(tmp_path / "obj" / "take.pc2")
    _, frames_ply = batch.read_pc2(tmp_path / "ply" / "take.pc2")
    np.testing.assert_array_equal(frames, frames_ply)
    v = data["vertices"]
    np.testing.assert_allclose(frames[0], v, atol=2e-6)
    oracle = largest_mm(tmp_path / "obj" / "take.pc2", v)
    assert oracle > 20.0                                                 # the grasp moved it
    for out, how in ((tmp_path / "obj", "up=Z forward=Y (--up-axis / --forward-axis)"),
                     (tmp_path / "ply", "up=Z forward=Y (the PLY importer's default)")):
        figures = checks(out)
        assert figures["mapped"] / 1510 > 0.5 and figures["warnings"] == []
        assert figures["mapped_fraction"] == pytest.approx(figures["mapped"] / 1510)
        assert figures["largest_displacement_mm"] == pytest.approx(oracle, rel=1e-5)
        assert figures["mesh_axes"] == how
    line = next(x for x in axes.stderr.splitlines() if x.startswith("take: mapped "))
    mapped = checks(tmp_path / "obj")["mapped"]
    assert line.startswith(f"take: mapped {mapped:,}/1,510 ({100 * mapped / 1510:.1f}%), "
                           f"largest displacement {oracle:.3g} mm (frame ")


def test_still_hand_warns_and_strict_fails_after_writing(data, tmp_path):
    """A log whose hand never leaves the bind pose: the mesh maps, no frame moves it."""
    out = tmp_path / "still"
    proc = cli(data["still"], "--mesh", data["ply"], "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "warning: the largest displacement over all frames is" in proc.stderr
    assert "the hand never moves from its bind pose" in proc.stderr
    assert "map onto the hand (under" not in proc.stderr                 # it maps
    figures = checks(out, "still")
    assert figures["mapped"] / 1510 > 0.5
    oracle = largest_mm(out / "still.pc2", data["vertices"])
    assert oracle < ZERO_DISPLACEMENT_MM
    assert figures["largest_displacement_mm"] == pytest.approx(oracle, rel=1e-5, abs=1e-9)
    strict = cli(data["still"], "--mesh", data["ply"], "--out", out, "--strict", "--resume")
    assert strict.returncode == 1, strict.stderr
    assert "already complete" not in strict.stderr                       # failures print no summary
    assert f"error: still: job still ({data['still']}, mesh {data['ply']}), --strict: the " \
        "largest displacement over all frames is" in strict.stderr
    assert (out / "still.pc2").exists()                                  # the outputs stay
    assert "warning:" not in strict.stderr                               # said once


def test_figures_of_a_resumed_job_count_the_frames_on_disk(data, tmp_path):
    """Bound to the grasp at the end, the mesh is displaced most in the first frames (the flat
    hand): a run cut after 20 frames and resumed takes that figure from the frames on disk, and
    gives the same figures as an uninterrupted run."""
    common = ["--mesh", data["ply"], "--bind-time", "0.99"]
    full = cli(data["take"], *common, "--out", tmp_path / "full")
    assert full.returncode == 0, full.stderr
    env = dict(os.environ, PYTHONPATH=PYTHONPATH, **{batch.STOP_AFTER_ENV: "20"})
    args = [sys.executable, "-m", "handsculpt", "batch", data["take"], *common, "--out",
            tmp_path / "cut"]
    cut = subprocess.run(list(map(str, args)), env=env, capture_output=True, text=True,
                         timeout=DEADLINE_S)
    assert cut.returncode == batch.STOP_EXIT_CODE, cut.stderr
    resumed = cli(data["take"], *common, "--out", tmp_path / "cut", "--resume")
    assert resumed.returncode == 0 and "resumed at frame 20" in resumed.stderr, resumed.stderr
    a, b = checks(tmp_path / "full"), checks(tmp_path / "cut")
    assert a == b and a["largest_displacement_frame"] < 20
    # The oracle: the bind-time rest is the mesh as written; frames 20.. displace it less.
    _, frames = batch.read_pc2(tmp_path / "full" / "take.pc2")
    by_frame = np.linalg.norm(frames - data["vertices"], axis=2).max(axis=1) / MM
    assert a["largest_displacement_mm"] == pytest.approx(by_frame.max(), rel=1e-5)
    assert by_frame[20:].max() < 0.9 * by_frame.max()


# ---------------------------------------------------------------------------------------------
# The figures themselves


def test_displacement_in_mm_through_the_anchor():
    rest = np.zeros((3, 3), np.float32)
    moved = np.array([[0.003, 0.004, 0.0], [0.0, 0.0, 0.001], [0.0, 0.0, 0.0]], np.float32)
    d = Displacement(rest, np.diag([MM, MM, MM, 1.0]))               # the default anchor
    d.show(rest, 0)
    assert d.largest_mm == 0.0 and d.frame == -1
    d.show(moved, 4)
    assert d.largest_mm == pytest.approx(5.0, rel=1e-6) and d.frame == 4
    # Not a similarity: local x is 2 mm per unit, y and z 1 mm.
    d = Displacement(rest, np.diag([0.5, 1.0, 1.0, 1.0]))
    d.show(np.array([[1.0, 0, 0], [0, 1.5, 0], [0, 0, 0]], np.float32), 2)
    assert d.largest_mm == pytest.approx(2.0) and d.frame == 2
    assert MIN_MAPPED_FRACTION == 0.01


def test_hints_name_the_convention_used(data):
    ply = mesh_axes(data["ply"]).hint()
    assert ply.startswith("the mesh was imported with up=Z forward=Y (the PLY importer's "
                          "default); a mesh written Y-up (most OBJ exporters) lands rotated: "
                          "try --up-axis Y --forward-axis=-Z; or it lies away from the palm")
    obj = mesh_axes(data["obj"], "Z", "Y")
    assert obj.up == "Z" and obj.forward == "Y" and not obj.default
    glb = mesh_axes(data["root"] / "hand.glb")
    assert glb.up is None and glb.hint() == (
        "it lies away from the palm: check its position and size against the anchor "
        "(--anchor) (the axes: glTF is Y-up by its specification; the importer converts it)")
