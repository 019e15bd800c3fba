"""scripts/bench-ab: what it refuses before building or timing anything (a REV that is not a
commit, unknown rows), how it reads a measuring process's figures, and its table's figures and
ratios on given numbers. Nothing here times anything or builds a core."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench_ab():
    sys.path.insert(0, str(ROOT / "scripts"))
    spec = importlib.util.spec_from_file_location("handsculpt_bench_ab", ROOT / "scripts/bench_ab.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        del sys.modules[spec.name]
        sys.path.remove(str(ROOT / "scripts"))


def fmt(seconds: float) -> str:
    return f"{seconds * 1e6:.2f} us"


# Given a REV that names no commit, when bench-ab is run, then it exits 2 with one line naming
# it, and builds nothing.
@pytest.mark.parametrize("rev", ["no-such-branch-xyz", "0123456789abcdef0123", "HEAD~100000"])
def test_a_rev_that_is_not_a_commit_is_refused_before_building(tmp_path, rev):
    scratch = tmp_path / "scratch"
    done = subprocess.run([str(ROOT / "scripts/bench-ab"), rev, "--scratch", str(scratch)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr == f"bench-ab: REV: {rev!r} is not a commit of this repository\n"
    assert done.stdout == ""
    assert not scratch.exists()


def test_a_tree_is_not_a_commit(bench_ab):
    tree = subprocess.run(["git", "rev-parse", "HEAD^{tree}"], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout.strip()
    with pytest.raises(ValueError, match=f"REV: '{tree}' is not a commit of this repository"):
        bench_ab.resolve(tree)
    assert bench_ab.resolve("HEAD") == subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
        check=True).stdout.strip()


def test_unknown_rows_and_counts_are_usage_errors(bench_ab, capsys):
    with pytest.raises(SystemExit) as exc:
        bench_ab.parser().parse_args(["HEAD", "--rows", "fit,warp"])
    assert exc.value.code == 2
    assert ("argument --rows: expected a comma-separated list of fit, fit-python, bind, deform, "
            "frame, got 'fit,warp'") in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench_ab.parser().parse_args(["HEAD", "--rounds", "0"])
    assert "argument --rounds: expected a positive integer, got '0'" in capsys.readouterr().err
    assert bench_ab.parser().parse_args(["HEAD", "--rows", "fit,deform"]).rows == ["fit", "deform"]


# Given what a measuring process printed, the figures are its last JSON line's; anything else
# is a BenchError naming the process and the row.
def test_worker_figures_are_the_last_json_line(bench_ab):
    out = "Blender quit\n{\"fit\": 1.0}\nRead prefs\n{\"fit\": 1.3e-06, \"deform\": 0.004}\n"
    assert bench_ab.worker_result(out, ["fit", "deform"], "A, round 1") == \
        {"fit": 1.3e-06, "deform": 0.004}
    assert bench_ab.worker_result(out, ["fit"], "A, round 1") == {"fit": 1.3e-06}


@pytest.mark.parametrize(
    "stdout, message",
    [
        ("", "B, round 2: the measuring process printed no figures (its last line: (nothing))"),
        ("Traceback\nboom\n", "B, round 2: the measuring process printed no figures (its last "
                              "line: boom)"),
        ('{"fit": 1e-06}\n', "B, round 2: the measuring process gave no time for 'deform' "
                             "(got {\"fit\": 1e-06})"),
        ('{"fit": 1e-06, "deform": 0}\n', "B, round 2: the measuring process gave no time for "
                                          "'deform' (got {\"fit\": 1e-06, \"deform\": 0})"),
        ('{"fit": "fast", "deform": 1}\n', "B, round 2: the measuring process gave no time for "
                                           "'fit' (got {\"fit\": \"fast\", \"deform\": 1})"),
    ],
    ids=["empty", "traceback", "missing-row", "zero", "not-a-number"],
)
def test_worker_output_without_figures_is_refused(bench_ab, stdout, message):
    with pytest.raises(bench_ab.BenchError) as exc:
        bench_ab.worker_result(stdout, ["fit", "deform"], "B, round 2")
    assert str(exc.value) == message


# Given each build's figures per round, the table gives each build's median and minimum and
# B / A of both, rows in the order asked, rows without figures left out.
def test_table_gives_medians_minima_and_their_ratios(bench_ab):
    a, b = "main (45d95a9751)", "this checkout"
    results = {
        a: {"fit": [4.4e-6, 4.0e-6, 5.0e-6], "deform": [2.0e-3, 2.2e-3, 1.8e-3], "bind": []},
        b: {"fit": [1.3e-6, 1.1e-6, 1.4e-6], "deform": [2.1e-3, 2.2e-3, 1.8e-3], "bind": []},
    }
    lines = bench_ab.table(results, (a, b), ["fit", "bind", "deform"], 100_000, fmt)
    assert lines == [
        "| row | A: main (45d95a9751) (median; min) | B: this checkout (median; min) "
        "| B / A (median; min) |",
        "|---|---|---|---|",
        "| fit (9x9 control points, C++) | 4.40 us; 4.00 us | 1.30 us; 1.10 us | 0.30x; 0.28x |",
        "| deform, 100,000 vertices | 2000.00 us; 1800.00 us | 2100.00 us; 1800.00 us "
        "| 1.05x; 1.00x |",
    ]


def test_the_median_of_an_even_count_is_the_mean_of_the_middle_two(bench_ab):
    results = {"A": {"fit": [1e-6, 4e-6, 2e-6, 3e-6]}, "B": {"fit": [2e-6, 2e-6, 6e-6, 10e-6]}}
    row = bench_ab.table(results, ("A", "B"), ["fit"], 10, fmt)[2]
    assert row == "| fit (9x9 control points, C++) | 2.50 us; 1.00 us | 4.00 us; 2.00 us " \
                  "| 1.60x; 2.00x |"


def test_callgrind_row_is_a_count(bench_ab):
    results = {"A": {"callgrind": [1234.6]}, "B": {"callgrind": [617.3]}}
    row = bench_ab.table(results, ("A", "B"), ["callgrind"], 10, fmt)[2]
    assert row == "| fit, instructions per refit (callgrind) | 1,235; 1,235 | 617; 617 " \
                  "| 0.50x; 0.50x |"


def test_rounds_alternate_which_build_goes_first(bench_ab):
    builds = [("A", "a"), ("B", "b")]
    order = [name for k in range(4) for name, _ in bench_ab.round_order(builds, k)]
    assert order == ["A", "B", "B", "A", "A", "B", "B", "A"]
    assert builds == [("A", "a"), ("B", "b")]


# Given B's module, A is built the way B was: a system g++ build leaves GCC's mark in the
# module, scripts/setup's zig clang build none.
def test_the_toolchain_is_read_from_the_module(bench_ab, tmp_path):
    gcc = tmp_path / "gcc.so"
    gcc.write_bytes(b"\x7fELF" + b"\0" * 64 + b"GCC: (Debian 12.2.0-14+deb12u1) 12.2.0\0")
    zig = tmp_path / "zig.so"
    zig.write_bytes(b"\x7fELF" + b"\0" * 64 + b"Linker: LLD 19.1.0\0")
    assert bench_ab.module_toolchain(gcc) == "system"
    assert bench_ab.module_toolchain(zig) == "zig"


def test_zig_is_refused_for_a_commit_without_its_toolchain_file(bench_ab, tmp_path):
    first = subprocess.run(["git", "rev-list", "--max-parents=0", "HEAD"], cwd=ROOT,
                           capture_output=True, text=True, check=True).stdout.split()[-1]
    assert not bench_ab.has_zig_toolchain(first)
    assert bench_ab.has_zig_toolchain("HEAD")
    with pytest.raises(bench_ab.BenchError) as exc:
        bench_ab.built_package(first, tmp_path / "scratch", 1, "zig")
    assert str(exc.value).startswith(f"{first[:12]} has no cmake/zig-toolchain.cmake: give "
                                     "--toolchain system")
    assert not (tmp_path / "scratch").exists()
