"""handsculpt batch outputs, with real bpy, real files and real processes: --resume checks every
finished output against its manifest (size, the PC2's frame count, sha256) and redoes what does
not match, naming it; a copied output folder resumes as itself; existing files of an output's
name are refused without --overwrite; every file is written atomically, so that a full disk (a
real file-size limit) fails the job with one line and leaves the old outputs whole."""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from handsculpt import batch  # noqa: E402
from handsculpt.plyio import write_ply  # noqa: E402

from test_batch import PYTHONPATH, cli, sphere_in_front, write_take  # noqa: E402

FORMATS = ("--format", "pc2", "ply")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("outputs")
    take = write_take(root / "take.hslog")
    short = write_take(root / "short.hslog", 0.1)          # 4 frames
    vertices, faces = sphere_in_front(take)
    mesh = root / "sphere.ply"
    write_ply(mesh, vertices, faces)
    data = {"root": root, "take": take, "short": short, "mesh": mesh, "n": len(vertices)}
    reference = root / "reference"
    done = cli(take, "--mesh", mesh, "--out", reference, *FORMATS)
    assert done.returncode == 0, done.stderr
    data["reference"] = reference
    return data


def finished(data, out: Path, *args) -> subprocess.CompletedProcess:
    done = cli(data["take"], "--mesh", data["mesh"], "--out", out, *FORMATS, *args)
    assert done.returncode == 0, done.stderr
    return done


def files_of(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.suffix in (".pc2", ".ply")}


def truncate(path: Path) -> None:
    os.truncate(path, path.stat().st_size - 100)


def flip(path: Path) -> None:
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0x01
    path.write_bytes(bytes(raw))


def recount(path: Path) -> None:
    """The PC2 header's frame count (its last int32) says 29: the size is the same."""
    with open(path, "r+b") as f:
        f.seek(28)
        f.write((29).to_bytes(4, "little"))


DIFFER = "its bytes differ from those written (its sha256 is not the manifest's)"
# What the damage is, to which file, and what the warning must say differed.
DAMAGES = [
    ("take.pc2", truncate, lambda size: f"{size - 100:,} bytes, the manifest says {size:,}"),
    ("take.pc2", flip, lambda size: DIFFER),
    ("take.pc2", Path.unlink, lambda size: "missing"),
    ("take.pc2", recount, lambda size: "its PC2 header says 29 frames, the manifest says 30"),
    ("take_ply/take_00007.ply", flip, lambda size: DIFFER),
    ("take_ply/take_00029.ply", truncate,
     lambda size: f"{size - 100:,} bytes, the manifest says {size:,}"),
    ("take_ply/take_00000.ply", Path.unlink, lambda size: "missing"),
]


@pytest.mark.parametrize("name, damage, said", DAMAGES,
                         ids=[f"{d[1].__name__}-{Path(d[0]).name}" for d in DAMAGES])
def test_resume_redoes_an_output_that_does_not_match_its_manifest(data, tmp_path, name, damage,
                                                                  said):
    out = tmp_path / "out"
    finished(data, out)
    target = out / name
    size = target.stat().st_size
    damage(target)
    resumed = cli(data["take"], "--mesh", data["mesh"], "--out", out, *FORMATS, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"warning: {target}: {said(size)}; job take done again" in resumed.stderr, \
        resumed.stderr
    assert "already complete" not in resumed.stderr and "take: 30 frames" in resumed.stderr
    assert files_of(out) == files_of(data["reference"])
    again = cli(data["take"], "--mesh", data["mesh"], "--out", out, *FORMATS, "--resume")
    assert again.returncode == 0 and "already complete, skipped" in again.stderr, again.stderr
    assert "warning" not in again.stderr


def test_the_manifest_names_its_files_relative_to_its_folder(data):
    manifest = json.loads((data["reference"] / "take.json").read_text())
    assert manifest["outputs"] == ["take.pc2", "take_ply"]
    entries = {e["path"]: e for e in manifest["files"]}
    assert sorted(entries) == ["take.pc2"] + [f"take_ply/take_{k:05d}.ply" for k in range(30)]
    pc2 = data["reference"] / "take.pc2"
    assert entries["take.pc2"]["size"] == pc2.stat().st_size
    assert entries["take.pc2"]["frames"] == 30
    assert entries["take.pc2"]["sha256"] == batch.manifest.digest(pc2)
    assert str(data["reference"]) not in json.dumps({k: v for k, v in manifest.items()
                                                     if k != "fingerprint"})


def test_a_copied_folder_resumes_as_itself(data, tmp_path):
    """Copy a finished folder, delete a PC2 in the copy and resume the copy: it is redone in the
    copy (whose .blend plays the copy's PC2) and the original is not touched."""
    original = tmp_path / "original"
    finished(data, original, "blend")
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in original.rglob("*")
              if p.is_file()}
    copy = tmp_path / "copy"
    shutil.copytree(original, copy)
    (copy / "take.pc2").unlink()
    resumed = cli(data["take"], "--mesh", data["mesh"], "--out", copy, *FORMATS, "blend",
                  "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"warning: {copy / 'take.pc2'}: missing; job take done again" in resumed.stderr
    assert (copy / "take.pc2").read_bytes() == (original / "take.pc2").read_bytes()
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in original.rglob("*")
            if p.is_file()} == before
    bpy.ops.wm.open_mainfile(filepath=str(copy / "take.blend"))
    mod = next(o for o in bpy.data.objects if o.type == "MESH").modifiers[-1]
    assert mod.filepath == "//take.pc2" and bpy.path.abspath(mod.filepath) == \
        str(copy / "take.pc2")
    bpy.ops.wm.read_factory_settings(use_empty=True)


def test_a_manifest_of_an_older_batch_is_not_trusted(data, tmp_path):
    """An older batch's manifest (absolute paths, no checksums) cannot be verified: redone."""
    out = tmp_path / "out"
    finished(data, out)
    manifest = json.loads((out / "take.json").read_text())
    old = {k: v for k, v in manifest.items() if k not in ("files", "manifest_version")}
    old["outputs"] = [str(out / p) for p in manifest["outputs"]]
    (out / "take.json").write_text(json.dumps(old))
    truncate(out / "take.pc2")
    resumed = cli(data["take"], "--mesh", data["mesh"], "--out", out, *FORMATS, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{out / 'take.json'}: written by an older batch, without checksums" in resumed.stderr
    assert files_of(out) == files_of(data["reference"])
    assert json.loads((out / "take.json").read_text())["manifest_version"] == 2


@pytest.mark.parametrize("name, formats", [("take.pc2", ()), ("take.blend", ("blend",)),
                                           ("take.json", ()), ("take_ply/mine.txt", ("ply",)),
                                           ("take.usdc", ("usd",))])
def test_an_existing_file_of_an_outputs_name_is_refused(data, tmp_path, name, formats):
    out = tmp_path / "out"
    mine = out / name
    mine.parent.mkdir(parents=True)
    mine.write_bytes(b"precious")
    shown = mine.parent if name.startswith("take_ply") else mine
    args = (data["take"], "--mesh", data["mesh"], "--out", out, "--format", "pc2", *formats)
    refused = cli(*args)
    assert refused.returncode == 2, refused.stderr
    assert refused.stderr.strip() == f"handsculpt batch: error: would overwrite {shown} (give " \
        "--overwrite to replace it, or --resume to go on with a run)"
    assert mine.read_bytes() == b"precious"
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == \
        sorted({Path(name).parts[0]})                              # nothing else written
    resumed = cli(*args, "--resume")             # no run wrote it: not a run to go on with
    assert resumed.returncode == 2, resumed.stderr
    assert resumed.stderr.strip() == f"handsculpt batch: error: would overwrite {shown}, which " \
        "no batch run wrote (no manifest, part or sidecar of its job beside it; give " \
        "--overwrite to replace it)"
    assert mine.read_bytes() == b"precious"
    done = cli(*args, "--overwrite")
    assert done.returncode == 0, done.stderr
    if shown == mine:
        assert mine.read_bytes() != b"precious"
    assert (out / "take.pc2").read_bytes() == (data["reference"] / "take.pc2").read_bytes()


@pytest.mark.parametrize("name", ["take.pc2", "take_ply/take_00003.ply"])
def test_a_linked_output_is_replaced_not_written_through(data, tmp_path, name):
    """An output's name taken by a link: refused without --overwrite; with it the link becomes
    the output's file and the file it pointed to is untouched (before, a PLY frame was written
    through the link)."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.write_bytes(b"precious")
    out = tmp_path / "out"
    link = out / name
    link.parent.mkdir(parents=True)
    link.symlink_to(elsewhere)
    args = (data["take"], "--mesh", data["mesh"], "--out", out, *FORMATS)
    refused = cli(*args)
    shown = link.parent if name.startswith("take_ply") else link
    assert refused.returncode == 2 and f"would overwrite {shown} " in refused.stderr, \
        refused.stderr
    done = cli(*args, "--overwrite")
    assert done.returncode == 0, done.stderr
    assert elsewhere.read_bytes() == b"precious" and not link.is_symlink()
    assert files_of(out) == files_of(data["reference"])


def limited_cli(args, limit: int) -> subprocess.CompletedProcess:
    """The command line with a file-size limit: the kernel refuses to grow a file past it
    (EFBIG), as a full disk refuses (ENOSPC)."""
    def limit_files():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = dict(os.environ, PYTHONPATH=PYTHONPATH)
    return subprocess.run([sys.executable, "-m", "handsculpt", "batch", *map(str, args)],
                          env=env, cwd=Path(args[0]).parent, capture_output=True, text=True,
                          timeout=120, preexec_fn=limit_files)


def test_a_full_disk_fails_the_job_in_one_line_and_keeps_the_old_outputs(data, tmp_path):
    """take's PC2 (543 kB) cannot be written under a 100 kB limit, short's (72 kB) can: take
    fails naming its file, short is written, and take's old outputs stay whole."""
    out = tmp_path / "out"
    args = [data["take"], data["short"], "--mesh", data["mesh"], "--out", out]
    first = cli(*args)
    assert first.returncode == 0, first.stderr
    old = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    os.unlink(out / "short.pc2")
    full = limited_cli([*args, "--overwrite"], 100_000)
    assert full.returncode == 1, full.stderr
    errors = [line for line in full.stderr.splitlines() if line.startswith("error: ")]
    assert errors == [f"error: take: cannot write {out / 'take.pc2.part'}: File too large"]
    assert "Traceback" not in full.stderr and "1 of 2 jobs failed" in full.stderr
    assert (out / "take.pc2").read_bytes() == old["take.pc2"]
    assert (out / "take.json").read_bytes() == old["take.json"]
    assert (out / "short.pc2").read_bytes() == old["short.pc2"]
    resumed = cli(*args, "--resume")           # the old take is still complete and whole
    assert resumed.returncode == 0 and "take: 30 frames" in resumed.stderr, resumed.stderr
    assert "already complete, skipped" in resumed.stderr


def test_an_output_that_cannot_be_written_fails_its_job_only(data, tmp_path):
    """A PLY frame's name taken by a folder: the job fails naming the file, the other finishes."""
    out = tmp_path / "out"
    (out / "take_ply" / "take_00003.ply").mkdir(parents=True)
    done = cli(data["take"], data["short"], "--mesh", data["mesh"], "--out", out, *FORMATS,
               "--overwrite")
    assert done.returncode == 1, done.stderr
    assert f"error: take: cannot write {out / 'take_ply' / 'take_00003.ply'}: it is a folder" \
        in done.stderr and "Traceback" not in done.stderr
    assert (out / "short.json").exists() and not (out / "take.json").exists()


def test_resume_removes_the_temporaries_a_killed_run_left(data, tmp_path):
    out = tmp_path / "out"
    cut = cli(data["take"], "--mesh", data["mesh"], "--out", out, *FORMATS,
              env={batch.STOP_AFTER_ENV: "9"})
    assert cut.returncode == batch.STOP_EXIT_CODE, cut.stderr
    left = [out / ".take.pc2.part.json.tmp-123-0a1b2c3d", out / ".take.json.tmp-123-0a1b2c3d",
            out / ".take.blend.tmp-9-00000000.blend@", out / "take_ply" /
            ".take_00009.ply.tmp-123-0a1b2c3d"]
    for path in left:
        path.write_bytes(b"half")
    mine = out / ".other.pc2.tmp-1-00000000"             # another job's: not this one's to touch
    mine.write_bytes(b"")
    resumed = cli(data["take"], "--mesh", data["mesh"], "--out", out, *FORMATS, "--resume")
    assert resumed.returncode == 0 and "resumed at frame 9" in resumed.stderr, resumed.stderr
    for path in left:
        assert f"warning: {path}: left over by an interrupted run, removed" in resumed.stderr
        assert not path.exists()
    assert mine.exists()
    assert files_of(out) == files_of(data["reference"])


def test_a_manifest_naming_a_file_outside_its_folder_is_not_trusted(data, tmp_path):
    """An entry '../take.pc2' names a file beside the folder, not in it: even where that file has
    the size and checksum the entry says, the job is redone and its own PC2 written again."""
    out = tmp_path / "out"
    finished(data, out)
    manifest_path = out / "take.json"
    manifest = json.loads(manifest_path.read_text())
    (out / "take.pc2").rename(tmp_path / "take.pc2")
    entry = next(e for e in manifest["files"] if e["path"] == "take.pc2")
    entry["path"] = "../take.pc2"
    manifest_path.write_text(json.dumps(manifest))
    resumed = cli(data["take"], "--mesh", data["mesh"], "--out", out, *FORMATS, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{manifest_path}: an entry of its files is not a path inside its folder" \
        in resumed.stderr and "already complete" not in resumed.stderr, resumed.stderr
    assert files_of(out) == files_of(data["reference"])


def test_a_linked_output_whose_target_is_missing_is_refused_too(data, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "take.pc2").symlink_to(tmp_path / "gone.pc2")
    refused = cli(data["take"], "--mesh", data["mesh"], "--out", out)
    assert refused.returncode == 2, refused.stderr
    assert f"would overwrite {out / 'take.pc2'} " in refused.stderr, refused.stderr
    assert (out / "take.pc2").is_symlink() and not (tmp_path / "gone.pc2").exists()
    done = cli(data["take"], "--mesh", data["mesh"], "--out", out, "--overwrite")
    assert done.returncode == 0, done.stderr
    assert not (out / "take.pc2").is_symlink() and not (tmp_path / "gone.pc2").exists()
    assert (out / "take.pc2").read_bytes() == (data["reference"] / "take.pc2").read_bytes()


KILLED_AFTER_RENAME = """
import os, runpy, signal, sys
real = os.replace
def replace(src, dst, *a, **k):
    real(src, dst, *a, **k)
    if str(src).endswith(".pc2.part"):           # the part has just become NAME.pc2
        os.kill(os.getpid(), signal.SIGKILL)
os.replace = replace
sys.argv = ["handsculpt", "batch", *sys.argv[1:]]
runpy.run_module("handsculpt", run_name="__main__")
"""


def test_resume_goes_on_from_a_run_killed_as_it_stitched(data, tmp_path):
    """SIGKILLed the moment the part took the PC2's name, before the manifest was complete:
    the incomplete manifest the stitcher wrote first still claims the names, so --resume redoes
    the job (exit 0, the uncut bytes); with no manifest at all the PC2 is nobody's: refused."""
    out = tmp_path / "out"
    args = [data["take"], "--mesh", data["mesh"], "--out", out, *FORMATS]
    killed = subprocess.run([sys.executable, "-c", KILLED_AFTER_RENAME, *map(str, args)],
                            env=dict(os.environ, PYTHONPATH=PYTHONPATH), cwd=tmp_path,
                            capture_output=True, text=True, timeout=120)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert (out / "take.pc2").exists() and not (out / "take.pc2.part").exists()
    pending = json.loads((out / "take.json").read_text())
    assert pending["complete"] is False and pending["fingerprint"], pending
    resumed = cli(*args, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert files_of(out) == files_of(data["reference"])
    assert json.loads((out / "take.json").read_text())["complete"] is True
    os.unlink(out / "take.json")
    refused = cli(*args, "--resume")
    assert refused.returncode == 2 and "which no batch run wrote" in refused.stderr, \
        refused.stderr
