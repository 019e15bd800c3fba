"""The catalog of scripts/mutate stays in step with the code: every active mutant applies (its old
text occurs exactly once in its file), names tests that exist, and the loader refuses bad entries
with the mutant and the field named. The mutation run itself is slow and not run here."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def mutate():
    spec = importlib.util.spec_from_file_location("handsculpt_mutate", ROOT / "scripts/mutate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module         # dataclasses look their module up by name
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        del sys.modules[spec.name]


def test_every_active_mutant_applies_and_names_existing_tests(mutate):
    mutants = mutate.load_catalog()
    assert len(mutants) >= 40
    for m in mutants:
        path = ROOT / m.file
        assert path.is_file(), f"{m.id}: {m.file} is missing"
        if not m.pending:
            count = path.read_text().count(m.old)
            assert count == 1, (f"{m.id}: its old text occurs {count} times in {m.file}; "
                                f"update its file in scripts/mutations/")
        for args in m.pytest:
            target = args[0].split("::")[0]
            assert (ROOT / target).is_file(), f"{m.id}: no test file {target}"
    files = {m.file for m in mutants if not m.pending}
    for wanted in ("cpp/src/deform.cpp", "cpp/src/kernels/kernels.cpp", "cpp/src/surface.cpp",
                   "cpp/src/grid.cpp", "cpp/src/bspline.cpp", "python/handsculpt/logs/reader.py",
                   "python/handsculpt/batch/plan.py", "python/handsculpt/blender/nodes.py"):
        assert wanted in files, f"no mutant of {wanted}"
    survivors = [m.id for m in mutants if m.why.startswith("(issue 10)")]
    assert len(survivors) == 4


@pytest.mark.parametrize("entry, match", [
    ('file = "a.py"\nold = "x"\nnew = "y"\nwhy = "w"\npytest = ["t.py"]', "mutant 1 .*id:"),
    ('id = "a"\nfile = "a.py"\nold = "x"\nnew = "x"\nwhy = "w"\npytest = ["t.py"]',
     r"mutant 1 \(a\): new: the same text as old"),
    ('id = "a"\nfile = "a.py"\nold = "x"\nnew = "y"\nwhy = "w"', r"\(a\): pytest: no test"),
    ('id = "a"\nfile = "a.py"\nold = "x"\nnew = "y"\nwhy = "w"\npytest = "t.py"',
     r"\(a\): pytest: expected a list"),
    ('id = "a"\nfile = "a.cpp"\nold = "x"\nnew = "y"\nwhy = "w"\nctest = 3',
     r"\(a\): ctest: expected a regular expression"),
])
def test_the_loader_names_the_mutant_and_the_field(mutate, tmp_path, entry, match):
    path = tmp_path / "mutants.toml"
    path.write_text("[[mutant]]\n" + entry + "\n")
    with pytest.raises(ValueError, match=match):
        mutate.load_catalog(path)


def test_the_loader_refuses_an_id_used_twice(mutate, tmp_path):
    entry = '[[mutant]]\nid = "a"\nfile = "a.cpp"\nold = "x"\nnew = "y"\nwhy = "w"\nctest = ""\n'
    path = tmp_path / "mutants.toml"
    path.write_text(entry + entry)
    with pytest.raises(ValueError, match=r"mutant 2 \(a\): id: used twice"):
        mutate.load_catalog(path)
    path.write_text(entry)
    (mutant,) = mutate.load_catalog(path)
    assert mutant.cpp and mutant.ctest == "" and mutant.pytest == ()


def test_a_mutant_is_applied_in_the_scratch_copy_and_undone(mutate, tmp_path):
    # A real scratch tree with a module and its test: a caught mutant is killed, an uncaught one
    # survives, a stale one is not applied, and the file is as before after each.
    src = tmp_path / "scratch" / "src"
    src.mkdir(parents=True)
    module = src / "sign.py"
    module.write_text("def sign(x):\n    return 1 if x > 0 else -1 if x < 0 else 0\n")
    (src / "test_sign.py").write_text(
        "from sign import sign\n\n\ndef test_sign():\n    assert sign(2) == 1 and sign(-3) == -1\n")
    logs = tmp_path / "logs"
    logs.mkdir()
    scratch = mutate.Scratch(tmp_path / "scratch", logs)
    scratch.dirty = False
    original = module.read_text()

    def outcome(old, new):
        m = mutate.Mutant(id=f"m{len(list(logs.iterdir()))}", file="sign.py", old=old, new=new,
                          why="test", pytest=(("test_sign.py",),))
        result = mutate.run_mutant(scratch, m, timeout=120.0)
        assert module.read_text() == original
        return result

    killed = outcome("return 1 if x > 0", "return -1 if x > 0")
    assert killed.status == "killed" and killed.detail == "test_sign.py::test_sign"
    assert outcome("else 0", "else 1").status == "survived"      # sign(0) is never asked
    stale = outcome("x >= 0", "x > 0")
    assert stale.status == "not-applied" and "found 0 times" in stale.detail
