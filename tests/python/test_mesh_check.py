"""batch's mesh check (handsculpt.meshcheck), on real files on disk: a PLY (ascii and
binary), OBJ or STL with a vertex that is not finite, cut off, with a face index out of range, or
with a header whose counts do not fit the file is refused naming the place, before Blender's
importer sets the vertex to the origin, imports part of the file, or crashes allocating; and the
batch command line exits 1 naming the file."""

from __future__ import annotations

import resource
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import handsculpt
from handsculpt.meshcheck import MeshFileError, check_mesh_file

# The package under test, as this process imports it (installed, or a tree on PYTHONPATH).
PYTHON = Path(handsculpt.__file__).parent.parent


def cube() -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def ply_header(fmt: str, nv: int, nf: int, index_type: str = "int") -> bytes:
    return (f"ply\nformat {fmt} 1.0\ncomment made by a test\nelement vertex {nv}\n"
            "property float x\nproperty float y\nproperty float z\n"
            f"element face {nf}\nproperty list uchar {index_type} vertex_indices\n"
            "end_header\n").encode()


def binary_ply(path: Path, v, f, order: str = "<") -> Path:
    fmt = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
    faces = np.empty(len(f), dtype=[("n", "u1"), ("i", order + "i4", 3)])
    faces["n"], faces["i"] = 3, f
    path.write_bytes(ply_header(fmt, len(v), len(f))
                     + np.asarray(v, dtype=order + "f4").tobytes() + faces.tobytes())
    return path


def ascii_ply(path: Path, v, f) -> Path:
    body = "".join(" ".join(repr(float(c)) for c in row) + "\n" for row in v)
    body += "".join("3 " + " ".join(str(int(i)) for i in row) + "\n" for row in f)
    path.write_bytes(ply_header("ascii", len(v), len(f)) + body.encode())
    return path


def obj(path: Path, v, f, text: str | None = None) -> Path:
    if text is not None:
        path.write_text(text)
        return path
    body = "# a test\no cube\n" + "".join("v " + " ".join(repr(float(c)) for c in row) + "\n"
                                          for row in v)
    body += "".join("f " + " ".join(str(int(i) + 1) for i in row) + "\n" for row in f)
    path.write_text(body)
    return path


def refused(path: Path) -> str:
    with pytest.raises(MeshFileError) as info:
        check_mesh_file(path)
    return str(info.value)


# ---------------------------------------------------------------------------------------------
# Valid files pass

def test_valid_meshes_pass(tmp_path):
    v, f = cube()
    for path in (binary_ply(tmp_path / "le.ply", v, f), binary_ply(tmp_path / "be.ply", v, f, ">"),
                 ascii_ply(tmp_path / "a.ply", v, f), obj(tmp_path / "c.obj", v, f)):
        check_mesh_file(path)
    # OBJ's negative indices count back from the last vertex defined: valid.
    check_mesh_file(obj(tmp_path / "neg.obj", v, f, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n"
                                                     "vt 0 0\nvn 0 0 1\nf 1/1/1 2/-1/1 3//-1\n"))
    (tmp_path / "notes.gltf").write_text("nan nan")        # left to its importer
    check_mesh_file(tmp_path / "notes.gltf")


# ---------------------------------------------------------------------------------------------
# Vertices that are not finite, named

@pytest.mark.parametrize("value, shown", [(np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf")])
def test_a_binary_ply_vertex_not_finite_is_named(tmp_path, value, shown):
    v, f = cube()
    v[5, 1] = value
    for order in "<>":
        message = refused(binary_ply(tmp_path / "m.ply", v, f, order))
        fmt = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
        header = len(ply_header(fmt, 8, 12))
        assert message == f"vertex 5 (byte {header + 5 * 12}) is not finite: y = {shown}"


def test_a_binary_ply_vertex_beyond_float32_as_double(tmp_path):
    """A double PLY: 1e300 is finite in the file, not in Blender's float32."""
    v, f = cube()
    v[2, 2] = 1e300
    header = ply_header("binary_little_endian", 8, 12).replace(b"float", b"double")
    faces = np.empty(12, dtype=[("n", "u1"), ("i", "<i4", 3)])
    faces["n"], faces["i"] = 3, f
    path = tmp_path / "d.ply"
    path.write_bytes(header + v.astype("<f8").tobytes() + faces.tobytes())
    assert refused(path).startswith("vertex 2 (byte") and \
        "z = 1e+300, beyond float32" in refused(path)


def test_an_ascii_ply_vertex_not_finite_names_its_line(tmp_path):
    v, f = cube()
    v[3, 0] = np.nan
    # 10 header lines: vertex 3 is line 14
    assert refused(ascii_ply(tmp_path / "a.ply", v, f)) == \
        "vertex 3 (line 14) is not finite: x = nan"


@pytest.mark.parametrize("word", ["nan", "inf", "-inf", "NaN", "1e39"])
def test_an_obj_vertex_not_finite_names_the_vertex_and_line(tmp_path, word):
    text = "o x\nv 0 0 0\nv 1 0 0\nv 0 %s 0\nf 1 2 3\n" % word
    message = refused(obj(tmp_path / "n.obj", None, None, text))
    assert message.startswith("line 4: vertex 3 is not finite: y = "), message


def test_a_long_obj_names_the_right_vertex(tmp_path):
    """The fast path over a whole run finds it; the line by line pass names it."""
    n = 200_000
    lines = ["v %d 0.5 0.25\n" % k for k in range(n)]
    lines[150_000] = "v 1 nan 2\n"
    path = obj(tmp_path / "big.obj", None, None, "".join(lines) + "f 1 2 3\n")
    assert refused(path) == "line 150001: vertex 150001 is not finite: y = nan"


# ---------------------------------------------------------------------------------------------
# Truncated files, naming the line or the byte

def test_a_binary_ply_cut_inside_its_faces_names_the_byte(tmp_path):
    v, f = cube()
    path = binary_ply(tmp_path / "cut.ply", v, f)
    data = path.read_bytes()
    header = len(ply_header("binary_little_endian", 8, 12))
    for cut in (1, 3, 12):
        path.write_bytes(data[:-cut])
        message = refused(path)
        assert message.startswith(f"the file ends at byte {len(data) - cut}, inside face 11 of "
                                  "12: it is cut off"), message
    path.write_bytes(data[:header + 8 * 12 + 13 * 5])      # cut after 5 faces
    assert refused(path) == f"the file ends at byte {header + 96 + 65}, inside face 5 of 12: " \
                            "it is cut off"


def test_a_binary_ply_cut_inside_its_vertices(tmp_path):
    v, f = cube()
    path = binary_ply(tmp_path / "cut.ply", v, f)
    header = len(ply_header("binary_little_endian", 8, 12))
    path.write_bytes(path.read_bytes()[:header + 50])
    assert "cut off or its header is wrong" in refused(path)


def test_an_ascii_ply_cut_off_names_the_line(tmp_path):
    v, f = cube()
    path = ascii_ply(tmp_path / "a.ply", v, f)
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:-3]))                  # the last 3 faces lost
    assert refused(path) == "the file ends at line 28, before face 9 of 12: it is cut off"
    path.write_bytes(b"".join(lines[:-1]) + lines[-1][:4])  # the last face cut mid-line
    message = refused(path)
    assert message.startswith("face 11 (line 30): expected vertex_indices, got '3 1'") and \
        message.endswith("the file is cut off"), message


@pytest.mark.parametrize("text, message", [
    ("v 0 0 0\nv 1 0 0\nv 0 1\nf 1 2 3\n", "line 3: expected 'v X Y Z'"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 1.5e\nf 1 2 3\n", "line 3: expected 'v X Y Z'"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "line 4: a face needs 3 corners or more"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1 2 3/1/\n", "line 5: face corner '3/1/' is not v, "),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1 2 3/\n", "line 5: face corner '3/' is not v, "
                                                      "v/vt, v//vn or v/vt/vn"),
    ("v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n", "line 3: face corner '3' names vertex 3, and only "
                                             "2 vertices are defined before this line"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2", "line 5: a face needs 3 corners or more, got "
                                                  "'f 1 2' on the last line, which has no "
                                                  "newline: the file is cut off"),
])
def test_an_obj_cut_off_mid_file_is_refused(tmp_path, text, message):
    assert refused(obj(tmp_path / "cut.obj", None, None, text)).startswith(message)


def test_a_real_obj_cut_at_every_byte_of_its_last_face(tmp_path):
    """Each cut that leaves the record incomplete is refused; a cut that leaves a valid shorter
    file (after a whole line or inside a last number's digits) cannot be seen."""
    v, f = cube()
    text = obj(tmp_path / "c.obj", v, f).read_text()
    last = text.rindex("f ")
    for cut in range(last + 1, len(text)):
        partial = text[:cut]
        path = obj(tmp_path / "cut.obj", None, None, partial)
        tail = partial[last:].split()
        complete = len(tail) == 4 and not partial.endswith("/")
        if complete:
            check_mesh_file(path)
        else:
            assert "cut off" in refused(path) or "3 corners" in refused(path), partial[last:]


def test_an_stl_cut_off(tmp_path):
    tri = np.zeros(2, dtype=[("n", "<f4", 3), ("c", "<f4", (3, 3)), ("a", "<u2")])
    tri["c"][1] = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    path = tmp_path / "b.stl"
    path.write_bytes(b"\0" * 80 + np.uint32(2).tobytes() + tri.tobytes())
    check_mesh_file(path)
    path.write_bytes(path.read_bytes()[:-7])
    assert refused(path) == "a binary STL of 2 triangles is 184 bytes, this file 177: it is cut " \
                            "off or its count is wrong"
    tri["c"][1, 2, 0] = np.nan
    path.write_bytes(b"\0" * 80 + np.uint32(2).tobytes() + tri.tobytes())
    assert refused(path) == "triangle 1 (byte 134) has a corner that is not finite"
    ascii_stl = tmp_path / "a.stl"
    ascii_stl.write_text("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                         "vertex 0 1 0\nendloop\nendfacet\n")
    assert "does not end with 'endsolid': it is cut off" in refused(ascii_stl)


# ---------------------------------------------------------------------------------------------
# Face indices out of range

@pytest.mark.parametrize("bad", [8, -1, 1000])
def test_a_ply_face_index_out_of_range(tmp_path, bad):
    v, f = cube()
    f[7, 2] = bad
    header = len(ply_header("binary_little_endian", 8, 12))
    assert refused(binary_ply(tmp_path / "b.ply", v, f)) == \
        f"face 7 (byte {header + 96 + 7 * 13}): vertex index {bad} is out of range (the file " \
        "has 8 vertices)"
    assert refused(ascii_ply(tmp_path / "a.ply", v, f)) == \
        f"face 7 (line {10 + 8 + 8}): vertex index {bad} is out of range (the file has 8 " \
        "vertices)"


def test_a_ply_of_mixed_polygons_checks_every_run(tmp_path):
    """Triangles then quads then triangles: each run of one length read as one array."""
    v, _ = cube()
    faces = [[0, 1, 3], [0, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7]]
    body = b"".join(np.uint8(len(r)).tobytes() + np.asarray(r, "<i4").tobytes() for r in faces)
    path = tmp_path / "mixed.ply"
    header = ply_header("binary_little_endian", 8, 5)
    path.write_bytes(header + v.astype("<f4").tobytes() + body)
    check_mesh_file(path)
    faces[4][2] = 9
    body = b"".join(np.uint8(len(r)).tobytes() + np.asarray(r, "<i4").tobytes() for r in faces)
    path.write_bytes(header + v.astype("<f4").tobytes() + body)
    assert refused(path).startswith("face 4 (byte"), refused(path)


@pytest.mark.parametrize("face, message", [
    ("f 1 2 4", "line 4: face corner '4' names vertex 4, and only 3 vertices are defined"),
    ("f 0 1 2", "line 4: face corner '0' names vertex 0"),
    ("f -1 -2 -4", "line 4: face corner '-4' names vertex -4, and only 3 vertices are defined"),
    ("f 1/2 2/1 3/1", "line 4: face corner '1/2' names texture coordinate 2, and only 1 "
                      "texture coordinate is defined"),
    ("f 1//-2 2//1 3//1", "line 4: face corner '1//-2' names normal -2"),
])
def test_an_obj_face_index_out_of_range(tmp_path, face, message):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\n%s\nv 1 1 1\n" % face
    text = text.replace("v 0 0 0\n", "vt 0 0\nvn 0 0 1\nv 0 0 0\n", 1)
    text = text.replace("line 4", "line 6")
    assert refused(obj(tmp_path / "r.obj", None, None, text)).startswith(
        message.replace("line 4", "line 6"))


# ---------------------------------------------------------------------------------------------
# Header counts that do not fit the file's size, checked before allocating

@pytest.mark.parametrize("fmt", ["binary_little_endian", "ascii"])
def test_a_header_claiming_2e9_vertices_is_refused_before_reading(tmp_path, fmt):
    path = tmp_path / "huge.ply"
    path.write_bytes(ply_header(fmt, 2_000_000_000, 0) + b"0 0 0\n" * 3)
    message = refused(path)
    assert message.startswith("the header declares 2000000000 vertices, 0 faces: at least"), \
        message
    assert "and the file has 18: it is cut off or its header is wrong" in message


def test_a_count_beyond_blenders_ints_is_refused(tmp_path):
    path = tmp_path / "huge.ply"
    path.write_bytes(ply_header("binary_little_endian", 2**31, 0))
    assert "2147483648 is more than the 2147483647 records Blender can hold" in refused(path)


LIMITED = textwrap.dedent("""
    import resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
    from handsculpt.meshcheck import MeshFileError, check_mesh_file
    try:
        check_mesh_file(sys.argv[1])
    except MeshFileError as exc:
        print("refused:", exc)
        sys.exit(1)
    print("accepted")
""")


@pytest.mark.skipif(not hasattr(resource, "RLIMIT_AS"), reason="needs RLIMIT_AS")
@pytest.mark.parametrize("faces", [0, 2_000_000_000])
def test_a_2e9_vertex_header_under_a_4gib_address_space(tmp_path, faces):
    """Where Blender's importer segfaulted allocating: a one-line error, no crash."""
    path = tmp_path / "huge.ply"
    path.write_bytes(ply_header("binary_little_endian", 2_000_000_000, faces) + b"\0" * 4096)
    proc = subprocess.run([sys.executable, "-c", LIMITED, str(path)], capture_output=True,
                          text=True, env={"PYTHONPATH": str(PYTHON)}, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout.startswith("refused: the header declares 2000000000 vertices"), proc.stdout


# ---------------------------------------------------------------------------------------------
# Block-wise on a big mesh

def test_a_million_vertex_ply_is_checked_without_per_vertex_python(tmp_path):
    """No per-vertex Python: checking a 1M-vertex, 2M-face binary PLY makes a bounded number of
    Python and C calls (blocks through numpy), far fewer than its vertices. Counted, not timed:
    the machines are shared."""
    rng = np.random.default_rng(1)
    v = rng.random((1_000_000, 3)).astype(np.float32)
    f = rng.integers(0, len(v), (2_000_000, 3))
    path = binary_ply(tmp_path / "big.ply", v, f)
    calls = [0]

    def count(frame, event, arg):
        if event in ("call", "c_call"):
            calls[0] += 1

    sys.setprofile(count)
    try:
        check_mesh_file(path)
    finally:
        sys.setprofile(None)
    assert 0 < calls[0] < 20_000, calls[0]
    v[999_999, 2] = np.nan
    binary_ply(path, v, f)
    assert refused(path).startswith("vertex 999999 (byte")


# ---------------------------------------------------------------------------------------------
# The whole-run fast paths agree with the line by line reading

GOOD_CORNERS = ["1", "2/1", "3//1", "1/1/1", "-1", "-2/-1/-1", "1//-1", "2/-1", "+1"]
BAD_CORNERS = ["1/", "/1", "1///1", "1/1/1/1", "1//1/1", "1/1//1", "1-", "--1", "1.5", "1e0",
               "0", "4", "-4", "1/2", "1//2", "1/1/2", "1f", "x"]


@pytest.mark.parametrize("corner", GOOD_CORNERS + BAD_CORNERS)
def test_a_face_corner_in_a_long_run(tmp_path, corner):
    """One corner among 3000 faces: refused naming its line exactly where the line by line
    reading refuses it, accepted otherwise."""
    head = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
    faces = ["f 1/1/1 2/1/1 3/1/1\n"] * 3000
    faces[1700] = f"f 1/1/1 2/1/1 {corner}\n"
    path = obj(tmp_path / "run.obj", None, None, head + "".join(faces))
    if corner in GOOD_CORNERS:
        check_mesh_file(path)
    else:
        assert refused(path).startswith("line 1706: face corner"), refused(path)


@pytest.mark.parametrize("form", ["f {a} {b} {c}", "f {a}/{a} {b}/{b} {c}/{c}",
                                  "f {a}//{a} {b}//{b} {c}//{c}", "f {a}/{a}/{a} {b}/{b}/{b} "
                                  "{c}/{c}/{c} {a}/{a}/{a}"])
def test_each_corner_form_is_range_checked_over_a_run(tmp_path, form):
    n = 1000
    head = "".join(f"v {k} 0 0\nvt 0 {k}\nvn 0 0 1\n" for k in range(n))
    faces = [form.format(a=k + 1, b=(k + 1) % n + 1, c=(k + 2) % n + 1) + "\n" for k in range(n)]
    path = obj(tmp_path / "run.obj", None, None, head + "".join(faces))
    check_mesh_file(path)
    faces[600] = form.format(a=601, b=602, c=n + 1) + "\n"
    path = obj(tmp_path / "run.obj", None, None, head + "".join(faces))
    assert refused(path).startswith(f"line {3 * n + 601}: face corner '{n + 1}"), refused(path)
    faces[600] = form.format(a=601, b=602, c=-(n + 1)) + "\n"
    path = obj(tmp_path / "run.obj", None, None, head + "".join(faces))
    assert refused(path).startswith(f"line {3 * n + 601}: face corner '-{n + 1}"), refused(path)


def test_a_vertex_run_with_shifted_numbers(tmp_path):
    """2 numbers on one line and 4 on the next add up to 3 each: still refused, naming the
    line (in OBJ and in an ascii PLY)."""
    lines = ["v 1 2 3\n"] * 1000
    lines[500], lines[501] = "v 1 2\n", "v 1 2 3 4\n"
    path = obj(tmp_path / "s.obj", None, None, "".join(lines) + "f 1 2 3\n")
    assert refused(path).startswith("line 501: expected 'v X Y Z'"), refused(path)
    v, f = cube()
    path = ascii_ply(tmp_path / "s.ply", v, f)
    rows = path.read_bytes().splitlines(keepends=True)
    rows[12], rows[13] = b"0.0 1.0\n", b"0.0 1.0 1.0 1.0\n"
    path.write_bytes(b"".join(rows))
    assert refused(path).startswith("vertex 2 (line 13)"), refused(path)
    rows = ascii_ply(path, v, f).read_bytes().splitlines(keepends=True)
    rows[20], rows[21] = b"3 0 1\n", b"3 0 1 2 3\n"
    path.write_bytes(b"".join(rows))
    assert refused(path).startswith("face 2 (line 21)"), refused(path)


def list_count_ply(path: Path, count: int, flags: bool) -> Path:
    """One face whose list claims `count` items (int counts), with or without a flags property
    after it (read record by record)."""
    header = ply_header("binary_little_endian", 3, 1, "int").replace(
        b"property list uchar int", b"property list int int")
    if flags:
        header = header.replace(b"end_header", b"property uchar flags\nend_header")
    path.write_bytes(header + np.zeros(9, "<f4").tobytes()
                     + np.array([count, 0, 1, 2], "<i4").tobytes() + (b"\0" if flags else b""))
    return path


@pytest.mark.parametrize("flags", [False, True])
def test_a_list_count_past_the_files_end_under_a_4gib_address_space(tmp_path, flags):
    """A face claiming 2e9 indices is refused before they are read (a read of 8 GB would
    allocate them); the same file with its true count passes."""
    check_mesh_file(list_count_ply(tmp_path / "ok.ply", 3, flags))
    path = list_count_ply(tmp_path / "k.ply", 2_000_000_000, flags)
    proc = subprocess.run([sys.executable, "-c", LIMITED, str(path)], capture_output=True,
                          text=True, env={"PYTHONPATH": str(PYTHON)}, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout.startswith("refused: the file ends at byte ") and "inside face 0 of 1: " \
        "it is cut off, or its list count is wrong (2000000000 items from byte " in proc.stdout \
        and f"need 8000000000 bytes, {12 + flags} are left)" in proc.stdout, proc.stdout


def test_faces_with_more_properties_are_range_checked(tmp_path):
    path = list_count_ply(tmp_path / "f.ply", 3, True)
    data = bytearray(path.read_bytes())
    data[-5:-1] = np.int32(3).tobytes()                     # the third index: 3 of 3 vertices
    path.write_bytes(bytes(data))
    assert "vertex index 3 is out of range (the file has 3 vertices)" in refused(path)


def ascii_stl(path: Path, triangles: int, bad: dict | None = None, end: bool = True) -> Path:
    """An indented ascii STL of `triangles` facets; bad: {vertex line number: its text}."""
    rows = ["solid test\n"]
    for t in range(triangles):
        rows += ["  facet normal 0 0 1\n", "    outer loop\n"]
        rows += [f"      vertex {t}.5 {k} -1e-3\n" for k in range(3)]
        rows += ["    endloop\n", "  endfacet\n"]
    for line, text in (bad or {}).items():
        assert rows[line - 1].lstrip().startswith("vertex")
        rows[line - 1] = text
    if end:
        rows.append("endsolid test\n")
    path.write_text("".join(rows))
    return path


@pytest.mark.parametrize("text, message", [
    ("      vertex 1 nan 2\n", "line 5004: a corner that is not finite (vertex 1 nan 2)"),
    ("      vertex 1 -inf 2\n", "line 5004: a corner that is not finite"),
    ("      vertex 1 2e40 2\n", "line 5004: a corner that is not finite"),
    ("      vertex 1 2\n", "line 5004: expected 'vertex X Y Z'"),
    ("      vertex 1 2 3 4\n", "line 5004: expected 'vertex X Y Z'"),
    ("      vertex 1 2 x\n", "line 5004: expected 'vertex X Y Z'"),
])
def test_an_ascii_stl_vertex_in_a_long_file_is_named(tmp_path, text, message):
    path = ascii_stl(tmp_path / "a.stl", 2000)
    check_mesh_file(path)
    # line 5004: facet 714's third vertex (7 lines a facet after the solid line)
    assert refused(ascii_stl(path, 2000, {5004: text})).startswith(message)
    assert "does not end with 'endsolid'" in refused(ascii_stl(path, 2000, end=False))


def test_an_obj_with_comments_after_its_records_passes(tmp_path):
    """Blender's OBJ importer reads `v 0 0 0 # a` and `f 1 2 3 # tri`: so does the check (the
    line by line reading, where the whole-run one sees a '#'), and still refuses what is bad."""
    text = "v 0 0 0 # a\nv 1 0 0\nv 0 1 0\t#b\nf 1 2 3 # tri\nf 1 2 3#\n"
    check_mesh_file(obj(tmp_path / "c.obj", None, None, text))
    bad = text.replace("f 1 2 3#", "f 1 2 4 # past the end")
    assert refused(obj(tmp_path / "c.obj", None, None, bad)).startswith(
        "line 5: face corner '4' names vertex 4")
    bad = text.replace("v 1 0 0", "v 1 0 # 0")
    assert refused(obj(tmp_path / "c.obj", None, None, bad)).startswith(
        "line 2: expected 'v X Y Z'")
