"""handsculpt.atomic: a file is replaced whole or left as it was, on real files and a real
file-size limit (RLIMIT_FSIZE makes the kernel refuse the write, as a full disk does)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from handsculpt.atomic import WriteError, atomic_open, atomic_path, is_temporary


def test_replaces_the_target_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "take.hslog"
    target.write_text("old")
    with atomic_open(target, "w") as f:
        f.write("new")
        assert target.read_text() == "old"         # not written through while open
    assert target.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["take.hslog"]


def test_an_exception_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "take.hslog"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_open(target, "w") as f:
            f.write("half")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["take.hslog"]


def test_a_symlink_target_is_replaced_not_written_through(tmp_path):
    elsewhere = tmp_path / "elsewhere.txt"
    elsewhere.write_text("precious")
    link = tmp_path / "out.txt"
    link.symlink_to(elsewhere)
    with atomic_open(link, "w") as f:
        f.write("new")
    assert elsewhere.read_text() == "precious"
    assert not link.is_symlink() and link.read_text() == "new"


@pytest.mark.parametrize("make, reason", [
    (lambda p: p.mkdir(), "it is a folder"),
    (lambda p: os.mkfifo(p), "not a regular file"),
])
def test_targets_that_cannot_become_a_file_are_refused(tmp_path, make, reason):
    target = tmp_path / "x"
    make(target)
    with pytest.raises(WriteError, match=reason) as info:
        with atomic_path(target):
            pass
    assert str(target) in str(info.value)


def test_a_missing_folder_is_named(tmp_path):
    with pytest.raises(WriteError, match="does not exist"):
        with atomic_open(tmp_path / "no" / "x", "w"):
            pass


def test_a_path_nothing_wrote_is_an_error(tmp_path):
    target = tmp_path / "x"
    with pytest.raises(WriteError, match="nothing was written"):
        with atomic_path(target):
            pass
    assert not target.exists()


def test_temporaries_are_recognised(tmp_path):
    with atomic_path(tmp_path / "a.pc2") as tmp:
        assert tmp.parent == tmp_path
        assert is_temporary(tmp) and is_temporary(tmp, "a.pc2") and not is_temporary(tmp, "b")
        tmp.write_bytes(b"x")
    assert not is_temporary(tmp_path / "a.pc2")


def test_a_refused_write_keeps_the_old_file_and_says_so_in_one_line(tmp_path):
    """The kernel refuses to grow a file past RLIMIT_FSIZE (EFBIG), as a full disk refuses with
    ENOSPC: the old file is kept whole and the error names it."""
    target = tmp_path / "take.hslog"
    target.write_bytes(b"old" * 1000)
    code = textwrap.dedent(f"""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        from handsculpt.atomic import atomic_open, WriteError
        try:
            with atomic_open({str(target)!r}) as f:
                for _ in range(100):
                    f.write(b"n" * 1000)
        except WriteError as exc:
            print(exc)
            sys.exit(3)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 3, done.stderr
    message = done.stdout.strip()
    assert message.startswith(f"cannot write {target}: ") and "\n" not in message
    assert target.read_bytes() == b"old" * 1000
    assert [p.name for p in tmp_path.iterdir()] == ["take.hslog"]
