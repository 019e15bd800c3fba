"""A/B benchmark: an earlier commit's core against this checkout's, alternating, in one run.

Run through scripts/bench-ab REV. Builds REV's package in a scratch folder (its tree by `git
archive`, its pybind11 core by cmake and ninja with the .venv's tools; kept per commit, so a
second run against the same REV builds nothing), then times the core rows of scripts/bench.py
(bench_common: the C++ fit, the fit through Python, bind and deform; and the Blender frame of
bench_blender) for A = REV and B = this checkout as it is (python/ with a core module built
into it, else the package scripts/setup installed from it), each measurement in a fresh process with that build's package first on the path,
A B, B A, A B ... for --rounds rounds (neither build always first). The table gives each
build's median and minimum per row and B / A: below 1 is B faster. --callgrind adds the fit's instruction count per refit of each
build under valgrind (exact, whatever else the machine runs).

Run it before putting a figure that moved down to the machine: one run of both builds on the
same machine at the same time tells the code's share from the machine's. `scripts/bench-ab
HEAD` on a clean checkout compares the code with itself: its ratios are the run's noise.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import sysconfig
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = ROOT / ".venv" / "bin"
DEFAULT_SCRATCH = ROOT / "build" / "bench-ab"
ROWS = ("fit", "fit-python", "bind", "deform", "frame")
# What the core module is built from: B's module is stale when one of these is newer.
CORE_SOURCES = ("cpp", "CMakeLists.txt")
ZIG_TOOLCHAIN = "cmake/zig-toolchain.cmake"


class BenchError(Exception):
    """A failed step (build, measurement); its message is the one line to print."""


def positive_int(text: str) -> int:
    """A positive integer (argparse type). The twin of handsculpt.batch.argtypes.positive_int,
    kept here on purpose: the workers parse these arguments too, and importing handsculpt
    before a worker has put its build's package first on the path would time the wrong build."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def row_list(text: str) -> list[str]:
    rows = [r for r in text.split(",") if r]
    unknown = [r for r in rows if r not in ROWS]
    if unknown or not rows:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(ROWS)}, "
                                         f"got {text!r}")
    return rows


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="scripts/bench-ab", description=__doc__.splitlines()[0])
    p.add_argument("rev", metavar="REV", help="the commit to compare against (A): a hash, a "
                   "branch, HEAD~3, ...")
    p.add_argument("--rounds", type=positive_int, default=5,
                   help="A B pairs of processes (default 5)")
    p.add_argument("--rows", type=row_list, default=list(ROWS),
                   help=f"which rows, comma-separated (default all: {','.join(ROWS)})")
    p.add_argument("--vertices", type=positive_int, default=100_000,
                   help="mesh size of bind, deform and the frame (default 100000)")
    p.add_argument("--fit-repeats", type=positive_int, default=200_000,
                   help="refits per fit figure, timed in --fit-batches batches (default 200000)")
    p.add_argument("--fit-batches", type=positive_int, default=200,
                   help="the fit's refits are timed in this many batches, the fastest batch's "
                   "mean kept (default 200: batches of 1,000 refits, about 1.5 ms, short enough "
                   "that some run unpreempted on a busy machine; 1: the mean of all, as "
                   "scripts/bench)")
    p.add_argument("--repeats", type=positive_int, default=30,
                   help="deforms (and Blender frames) per figure, their median kept (default 30)")
    p.add_argument("--callgrind", action="store_true",
                   help="also count the fit's instructions per refit under valgrind")
    p.add_argument("--scratch", type=Path, default=DEFAULT_SCRATCH,
                   help="where REV is built, one folder per commit (default build/bench-ab)")
    p.add_argument("--toolchain", choices=("auto", "system", "zig"), default="auto",
                   help="how REV's core is built: the system compiler, or zig's clang as "
                   "scripts/setup builds it; auto (the default): as B's module was, so that the "
                   "two builds differ only by their code")
    p.add_argument("--jobs", type=positive_int, default=2,
                   help="parallel compile jobs of REV's build (default 2)")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--refits", type=positive_int, default=None, help=argparse.SUPPRESS)
    return p


# --- the two builds -------------------------------------------------------------------------------

def resolve(rev: str) -> str:
    done = subprocess.run(["git", "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
                          cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0 or not done.stdout.strip():
        raise ValueError(f"REV: {rev!r} is not a commit of this repository")
    return done.stdout.strip()


def modules(package: Path) -> list[Path]:
    return sorted(package.glob("_core*.so")) + sorted(package.glob("_core*.pyd"))


def current_package() -> Path:
    """B: this checkout's package with its core module: python/ where a module was built into
    it, else this environment's site-packages, where scripts/setup installs the package built
    from this tree; BenchError when neither has one. Warns when a core source is newer than the
    module (then B is not quite this checkout)."""
    python = ROOT / "python"
    installed = Path(sysconfig.get_paths()["platlib"])
    folder = next((f for f in (python, installed) if modules(f / "handsculpt")), None)
    if folder is None:
        raise BenchError(f"no built core module (_core*.so) in {python / 'handsculpt'} or "
                         f"{installed / 'handsculpt'}: build it first (scripts/setup)")
    found = modules(folder / "handsculpt")
    built = found[0].stat().st_mtime
    newer = [p for name in CORE_SOURCES for p in ([ROOT / name] if (ROOT / name).is_file()
                                                  else (ROOT / name).rglob("*"))
             if p.is_file() and p.stat().st_mtime > built]
    if newer:
        print(f"bench-ab: note: {newer[0].relative_to(ROOT)} is newer than {found[0]}: "
              "B's core may not be built from this checkout's C++ (scripts/setup rebuilds it)",
              file=sys.stderr)
    return folder


def module_toolchain(module: Path) -> str:
    """How a core module was built, as far as it tells: "system" when it carries GCC's mark (a
    plain cmake build with the system g++), else "zig" (zig's clang through
    cmake/zig-toolchain.cmake marks it "clang version ... ziglang", and scripts/setup's
    scikit-build wheel is stripped of marks)."""
    return "system" if b"GCC: (" in module.read_bytes() else "zig"


def has_zig_toolchain(commit: str) -> bool:
    return subprocess.run(["git", "cat-file", "-e", f"{commit}:{ZIG_TOOLCHAIN}"], cwd=ROOT,
                          capture_output=True).returncode == 0


def built_package(commit: str, scratch: Path, jobs: int, toolchain: str = "system") -> Path:
    """A: REV's python/ folder in scratch/COMMIT/src (COMMIT-zig/src for the zig toolchain)
    with its core built into it by `toolchain` (reused when it is there already)."""
    if toolchain == "zig" and not has_zig_toolchain(commit):
        raise BenchError(f"{commit[:12]} has no {ZIG_TOOLCHAIN}: give --toolchain system, with "
                         "B's module built by the system compiler too (cmake -S . -B BUILD, then "
                         "copy its _core module into python/handsculpt/)")
    folder = scratch / (commit if toolchain == "system" else f"{commit}-zig")
    src, build = folder / "src", folder / "build"
    package = src / "python" / "handsculpt"
    if modules(package):
        return src / "python"
    log = folder / "build.log"
    folder.mkdir(parents=True, exist_ok=True)
    if not (src / "CMakeLists.txt").is_file():
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            archive = Path(tmp) / "tree.tar"
            with archive.open("wb") as out:
                subprocess.run(["git", "archive", "--format=tar", commit], cwd=ROOT, stdout=out,
                               check=True)
            shutil.rmtree(src, ignore_errors=True)
            with tarfile.open(archive) as tar:
                tar.extractall(src, filter="data")
    print(f"bench-ab: building {commit[:12]}'s core in {build} (log: {log})", file=sys.stderr)
    pybind11_dir = subprocess.run([str(VENV_BIN / "python"), "-m", "pybind11", "--cmakedir"],
                                  check=True, capture_output=True, text=True).stdout.strip()
    steps = [[str(VENV_BIN / "cmake"), "-S", str(src), "-B", str(build), "-G", "Ninja",
              f"-DCMAKE_MAKE_PROGRAM={VENV_BIN / 'ninja'}", "-DCMAKE_BUILD_TYPE=Release",
              "-DHANDSCULPT_PYTHON=ON",
              f"-DPython_EXECUTABLE={VENV_BIN / 'python'}", f"-Dpybind11_DIR={pybind11_dir}",
              *([f"-DCMAKE_TOOLCHAIN_FILE={src / ZIG_TOOLCHAIN}"] if toolchain == "zig" else [])],
             [str(VENV_BIN / "ninja"), "-C", str(build), "-j", str(jobs), "_core"]]
    with log.open("ab") as out:
        for step in steps:
            if subprocess.run(step, stdout=out, stderr=subprocess.STDOUT).returncode != 0:
                raise BenchError(f"building {commit[:12]}'s core failed; see {log}")
    from handsculpt.atomic import atomic_path  # this checkout's (B's) package  # noqa: PLC0415

    for module in modules(build):
        with atomic_path(package / module.name) as tmp:
            shutil.copyfile(module, tmp)
    if not modules(package):
        raise BenchError(f"building {commit[:12]}'s core gave no module in {build}")
    return src / "python"


# --- measuring, in a worker process per build and round ---------------------------------------

def measure(rows: list[str], args) -> dict[str, float]:
    """Seconds per row in this process (its handsculpt the build's)."""
    import bench_common as bc  # noqa: PLC0415

    scene = bc.CoreScene.make()
    out = {}
    if "fit" in rows:
        out["fit"] = bc.time_fit(scene, args.fit_repeats, args.fit_batches)
    if "fit-python" in rows:
        out["fit-python"] = bc.time_fit_python(scene)
    if "bind" in rows or "deform" in rows:
        vertices = scene.mesh(args.vertices)
        binding, seconds = bc.time_bind(scene, vertices)
        if "bind" in rows:
            out["bind"] = seconds
        if "deform" in rows:
            out["deform"] = bc.time_deform(scene, binding, vertices, args.repeats)
    if "frame" in rows:
        import bench_blender  # noqa: PLC0415

        out["frame"] = bench_blender.frame_time(args.vertices, args.repeats)
    return out


def worker(args) -> None:
    if args.refits:                  # the callgrind run: refits and nothing else
        import bench_common as bc  # noqa: PLC0415

        bc.time_fit(bc.CoreScene.make(), args.refits)
        return
    print(json.dumps(measure(args.rows, args)))


def worker_command(args, *more: str) -> list[str]:
    return [str(VENV_BIN / "python"), str(Path(__file__).resolve()), args.rev, "--worker",
            "--rows", ",".join(args.rows), "--vertices", str(args.vertices), "--fit-repeats",
            str(args.fit_repeats), "--fit-batches", str(args.fit_batches), "--repeats", str(args.repeats), *more]


def run_worker(python_dir: Path, command: list[str], what: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(python_dir), PYTHONDONTWRITEBYTECODE="1")
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or ["(no output)"]
        raise BenchError(f"{what}: the measuring process failed (exit {done.returncode}): "
                         f"{tail[0]}")
    return done


def worker_result(stdout: str, rows: list[str], what: str) -> dict[str, float]:
    """The seconds per row a measuring process printed: its last line that is a JSON object
    (Blender may print lines of its own before it). BenchError unless it gives a positive,
    finite figure for each of `rows`."""
    for line in reversed(stdout.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                found = json.loads(line)
            except ValueError:
                break
            figures = {}
            for row in rows:
                value = found.get(row) if isinstance(found, dict) else None
                if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                        not 0.0 < value < float("inf"):
                    raise BenchError(f"{what}: the measuring process gave no time for {row!r} "
                                     f"(got {line[:80]})")
                figures[row] = float(value)
            return figures
    raise BenchError(f"{what}: the measuring process printed no figures (its last line: "
                     f"{(stdout.strip().splitlines() or ['(nothing)'])[-1][:80]})")


def instructions_per_refit(python_dir: Path, args, what: str, refits: int = 2000) -> float:
    """The fit's instructions per refit: callgrind counting inside HandSurface::Refit only."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise BenchError("--callgrind: valgrind is not installed")
    command = [valgrind, "--tool=callgrind", "--collect-atstart=no",
               "--toggle-collect=*HandSurface::Refit*", "--callgrind-out-file=/dev/null",
               *worker_command(args, "--refits", str(refits))]
    done = run_worker(python_dir, command, what)
    found = re.search(r"Collected\s*:\s*(\d+)", done.stderr)
    if found is None or int(found.group(1)) == 0:
        raise BenchError(f"{what}: callgrind counted nothing in HandSurface::Refit")
    return int(found.group(1)) / refits


# --- the table --------------------------------------------------------------------------------------

def row_label(row: str, vertices: int) -> str:
    return {"fit": "fit (9x9 control points, C++)", "fit-python": "fit through Python `refit()`",
            "bind": f"bind, {vertices:,} vertices", "deform": f"deform, {vertices:,} vertices",
            "frame": f"Blender frame end to end, {vertices:,} vertices",
            "callgrind": "fit, instructions per refit (callgrind)"}[row]


def table(results: dict[str, dict[str, list[float]]], names: tuple[str, str], rows: list[str],
          vertices: int, fmt) -> list[str]:
    """Markdown lines: per row each build's median and minimum, and B / A of both."""
    a, b = names
    lines = [f"| row | A: {a} (median; min) | B: {b} (median; min) | B / A (median; min) |",
             "|---|---|---|---|"]
    for row in rows:
        if not results[a].get(row):
            continue
        fa, fb = results[a][row], results[b][row]
        show = (lambda x: f"{x:,.0f}") if row == "callgrind" else fmt
        ma, mb = statistics.median(fa), statistics.median(fb)
        cells = [row_label(row, vertices),
                 f"{show(ma)}; {show(min(fa))}", f"{show(mb)}; {show(min(fb))}",
                 f"{mb / ma:.2f}x; {min(fb) / min(fa):.2f}x"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def round_order(builds: list, k: int) -> list:
    """The builds in the order round k runs them: A B, then B A, A B, ... (A B B A A B ...), so
    that neither build always goes first (the first process of a pair can find the machine in
    another state than the second)."""
    return list(builds) if k % 2 == 0 else list(reversed(builds))


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.worker:
        worker(args)
        return 0
    try:
        commit = resolve(args.rev)
    except ValueError as exc:
        print(f"bench-ab: {exc}", file=sys.stderr)
        return 2
    try:
        b_dir = current_package()
        sys.path.insert(0, str(b_dir))
        b_toolchain = module_toolchain(modules(b_dir / "handsculpt")[0])
        toolchain = b_toolchain if args.toolchain == "auto" else args.toolchain
        if toolchain != b_toolchain:
            print(f"bench-ab: note: B's module looks built by the {b_toolchain} toolchain, A's "
                  f"is built by the {toolchain} one: the ratios mix compilers with code",
                  file=sys.stderr)
        a_dir = built_package(commit, args.scratch.resolve(), args.jobs, toolchain)
        names = (f"{args.rev} ({commit[:10]})", "this checkout")
        builds = list(zip(names, (a_dir, b_dir)))
        results: dict[str, dict[str, list[float]]] = {n: {r: [] for r in args.rows}
                                                      for n in names}
        for k in range(args.rounds):
            for name, python_dir in round_order(builds, k):
                what = f"{name}, round {k + 1}"
                done = run_worker(python_dir, worker_command(args), what)
                for row, seconds in worker_result(done.stdout, args.rows, what).items():
                    results[name][row].append(seconds)
        rows = list(args.rows)
        if args.callgrind:
            for name, python_dir in builds:
                results[name]["callgrind"] = [instructions_per_refit(python_dir, args, name)]
            rows.append("callgrind")
    except BenchError as exc:
        print(f"bench-ab: {exc}", file=sys.stderr)
        return 1
    from bench_common import fmt_time  # noqa: PLC0415

    print(f"A: {args.rev} = {commit}, its core built in {a_dir.parent.parent} by the "
          f"{toolchain} toolchain")
    print(f"B: this checkout, {b_dir} (its core module: {b_toolchain} toolchain)")
    print(f"{args.rounds} rounds, A B B A A B ..., each build in a fresh process per round; "
          f"per process: the fit the fastest of {args.fit_batches} batches of "
          f"{max(1, args.fit_repeats // args.fit_batches):,} refits (mean per refit), bind the "
          f"fastest of 5, deform and the frame the median of {args.repeats}\n")
    print("\n".join(table(results, names, rows, args.vertices, fmt_time)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
