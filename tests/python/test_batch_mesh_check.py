"""handsculpt batch with a damaged mesh, real bpy and real processes: a PLY with a NaN vertex, an
OBJ cut off mid-file, a face index out of range and a PLY header claiming 2e9 vertices each fail
the job with exit 1 and one line naming the file and the place, and write no output (Blender's
importers set the vertex to the origin, imported part of the file, accepted the face, or crashed
allocating)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import handsculpt as hs  # noqa: E402
from handsculpt import batch, sample  # noqa: E402
from handsculpt.devices.simulated import SimulatedGlove  # noqa: E402
from handsculpt.logs import LogWriter  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402

PYTHONPATH = str(Path(hs.__file__).parent.parent)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("meshes")
    glove = SimulatedGlove(sequence=[("flat", 0.3), ("grasp", 0.7)], loop=False)
    take = root / "take.hslog"
    with LogWriter(take, sensors=22, rate_hz=100.0) as writer:
        for t in np.arange(0.0, 0.3, 0.01):
            writer.write(float(t), glove.raw_at(float(t)))
    vertices, faces = sample.uv_sphere(200, np.zeros(3), 0.05)
    good = root / "good.ply"
    write_ply(good, vertices, faces)
    data = good.read_bytes()
    header = data.index(b"end_header\n") + len(b"end_header\n")
    nan = bytearray(data)
    nan[header + 12 * 7 + 4:header + 12 * 7 + 8] = np.float32(np.nan).tobytes()
    (root / "nan.ply").write_bytes(bytes(nan))
    text = "".join("v %r %r %r\n" % tuple(map(float, v)) for v in vertices)
    text += "".join("f %d %d %d\n" % tuple(f + 1) for f in faces)
    (root / "cut.obj").write_text(text[:len(text) // 2].rsplit(" ", 1)[0])    # inside a v line
    (root / "range.obj").write_text(text.replace("f 1 ", f"f {len(vertices) + 1} ", 1))
    (root / "huge.ply").write_bytes(data[:header].replace(
        f"element vertex {len(vertices)}".encode(), b"element vertex 2000000000") + b"\0" * 64)
    return {"root": root, "take": take, "n": len(vertices), "header": header}


def cli(*args):
    return subprocess.run([sys.executable, "-m", "handsculpt", "batch", *map(str, args)],
                          env=dict(os.environ, PYTHONPATH=PYTHONPATH), cwd=Path(args[0]).parent,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("name, message", [
    ("nan.ply", "vertex 7 (byte {vertex7}) is not finite: y = nan"),
    ("cut.obj", "on the last line, which has no newline: the file is cut off"),
    ("range.obj", "face corner '{past}' names vertex {past}, and only {n} vertices are defined"),
    ("huge.ply", "the header declares 2000000000 vertices"),
])
def test_a_damaged_mesh_fails_the_job_naming_the_file(data, tmp_path, name, message):
    mesh = data["root"] / name
    out = tmp_path / "out"
    proc = cli(data["take"], "--mesh", mesh, "--out", out)
    assert proc.returncode == 1, proc.stderr[-3000:]
    expected = message.format(vertex7=data["header"] + 7 * 12, past=data["n"] + 1, n=data["n"])
    line = next((ln for ln in proc.stderr.splitlines() if str(mesh) in ln), "")
    assert expected in line, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    assert not list(out.glob("*.pc2"))


def test_the_api_says_the_same(data, tmp_path):
    settings = batch.BatchSettings()
    mesh = data["root"] / "nan.ply"
    [result] = batch.run_batch(batch.make_jobs([data["take"]], mesh, tmp_path / "o", settings),
                               quiet=True)
    assert not result.ok and result.error.startswith(f"{mesh}: vertex 7 (byte"), result.error


def test_a_fifo_or_a_device_is_refused_as_a_mesh_or_a_log(data, tmp_path):
    """A named pipe or a device is named as what it is and never read (no writer waited for):
    the job fails, exit 1 (was "no such mesh file" / "no such log file")."""
    fifo_mesh, fifo_log = tmp_path / "mesh.ply", tmp_path / "take.hslog"
    os.mkfifo(fifo_mesh)
    os.mkfifo(fifo_log)
    for args, named, what in (
            ((data["take"], "--mesh", fifo_mesh), fifo_mesh, "a FIFO (a named pipe)"),
            ((data["take"], "--mesh", "/dev/zero"), "/dev/zero", "a device"),
            ((fifo_log, "--mesh", data["root"] / "good.ply"), fifo_log, "a FIFO (a named pipe)")):
        proc = cli(*args, "--out", tmp_path / "out")
        assert proc.returncode == 1, proc.stderr[-3000:]
        assert f"{named}: {what}, not a regular file" in proc.stderr, proc.stderr[-3000:]
        assert "Traceback" not in proc.stderr and "no such" not in proc.stderr
