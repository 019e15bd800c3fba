"""Mutation run: does the test suite hold every behaviour the curated mutants change?

Run through scripts/mutate. Each mutant of the catalog (every scripts/mutations/*.toml, in name
order: mutants.toml for the core and the early modules, one file per area after it) replaces one
exact text (which must occur exactly once) in one file by another: a sign, a comparison, an
off-by-one, a dropped check. The mutants are applied one at a time in a scratch copy of this checkout (never in
the source tree), with the tests named for each; a mutant is killed when one of them fails (or
runs past the time limit), and survives when they all pass. The scratch copy and its build folder
are kept between runs (default /tmp/handsculpt-mutate-$USER), so that the C++ is rebuilt
incrementally: only a C++ mutant (or its undoing) recompiles anything.

Before the mutants, every test command is run once unmutated: a command that fails there would
kill every mutant it is given, so the run stops instead.
"""

from __future__ import annotations

import argparse
import dataclasses
import filecmp
import getpass
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CATALOG = ROOT / "scripts" / "mutations"       # every *.toml in it, in name order
VENV_PYTHON = ROOT / ".venv" / "bin" / "python"
CPP_SUFFIXES = (".cpp", ".hpp", ".h")
# Seconds one mutant's build and tests may take in all before it counts as killed (a hang).
DEFAULT_TIMEOUT_S = 900.0
# Paths of the checkout that are never copied into the scratch tree (built or local state).
SKIP_PARTS = {".venv", ".venv-3.13", "build", "dist", "out", ".git", "__pycache__"}


@dataclasses.dataclass(frozen=True)
class Mutant:
    """One mutation: `old` (exactly once in `file`) becomes `new`; `pytest` and `ctest` catch it."""

    id: str
    file: str
    old: str
    new: str
    why: str
    pytest: tuple[tuple[str, ...], ...] = ()
    ctest: str | None = None
    pending: str | None = None      # why it is not run by default (run it by id)

    @property
    def cpp(self) -> bool:
        return self.file.endswith(CPP_SUFFIXES)


@dataclasses.dataclass
class Outcome:
    mutant: Mutant
    status: str     # killed, survived, timeout; not run: not-applied, build-failed, no-tests
    seconds: float
    detail: str = ""


class CatalogError(ValueError):
    """A malformed catalog entry; the message names the mutant and the field."""


def load_catalog(path: Path = CATALOG) -> list[Mutant]:
    """The mutants of the catalog (a .toml file, or a folder of them), checked field by field;
    an id may be used once in the whole catalog."""
    files = sorted(path.glob("*.toml")) if path.is_dir() else [path]
    mutants: list[Mutant] = []
    seen: set[str] = set()
    for file in files:
        mutants += _load_file(file, seen)
    return mutants


def _load_file(path: Path, seen: set[str]) -> list[Mutant]:
    with path.open("rb") as f:
        data = tomllib.load(f)
    mutants = []
    for k, entry in enumerate(data.get("mutant", [])):
        where = f"{path.name}: mutant {k + 1} ({entry.get('id', 'no id')})"
        for field in ("id", "file", "old", "new", "why"):
            if not isinstance(entry.get(field), str):
                raise CatalogError(f"{where}: {field}: expected a string")
        if entry["id"] in seen:
            raise CatalogError(f"{where}: id: used twice")
        seen.add(entry["id"])
        if entry["old"] == entry["new"]:
            raise CatalogError(f"{where}: new: the same text as old")
        tests = entry.get("pytest", [])
        if not (isinstance(tests, list) and all(isinstance(t, str) for t in tests)):
            raise CatalogError(f"{where}: pytest: expected a list of strings")
        ctest = entry.get("ctest")
        if ctest is not None and not isinstance(ctest, str):
            raise CatalogError(f"{where}: ctest: expected a regular expression")
        is_cpp = entry["file"].endswith(CPP_SUFFIXES)
        if not tests and not (is_cpp and ctest is not None):
            raise CatalogError(f"{where}: pytest: no test is named to catch it")
        mutants.append(Mutant(id=entry["id"], file=entry["file"], old=entry["old"],
                              new=entry["new"], why=entry["why"],
                              pytest=tuple(tuple(shlex.split(t)) for t in tests),
                              ctest=ctest if is_cpp else None, pending=entry.get("pending")))
    return mutants


# --- the scratch tree ---------------------------------------------------------------------------

def source_files() -> list[str]:
    """What git would see of the checkout: tracked files plus untracked ones it does not ignore."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            cwd=ROOT, check=True, capture_output=True).stdout.decode()
    files = []
    for name in listed.split("\0"):
        if name and not SKIP_PARTS & set(Path(name).parts) and (ROOT / name).is_file():
            files.append(name)
    return files


def sync_scratch(scratch: Path) -> None:
    """Copies the checkout into scratch/src, only what differs (so ninja rebuilds just that; a
    copied file gets a new time, so a file left mutated by a killed run is rebuilt too)."""
    src = scratch / "src"
    wanted = set(source_files())
    for name in sorted(wanted):
        target = src / name
        if target.is_file() and filecmp.cmp(ROOT / name, target, shallow=False):
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / name, target)
        shutil.copymode(ROOT / name, target)
    for path in sorted(src.rglob("*"), reverse=True):      # files deleted from the checkout
        rel = path.relative_to(src).as_posix()
        if path.is_file() and rel not in wanted and not SKIP_PARTS & set(Path(rel).parts) \
                and not rel.startswith("python/handsculpt/_core"):
            path.unlink()


class Scratch:
    """The scratch copy: its build folder, the core module inside its package, its test runs."""

    def __init__(self, root: Path, log_dir: Path):
        self.root = root
        self.src = root / "src"
        self.build = root / "build"
        self.log_dir = log_dir
        self.dirty = True           # the core module may not match the sources

    def run(self, args: list[str], log: Path, timeout: float, env: dict | None = None) -> int:
        """Runs a command in its own process group; its exit code, -9 when it passed `timeout`."""
        with log.open("ab") as out:
            out.write(f"\n$ {' '.join(args)}\n".encode())
            out.flush()
            process = subprocess.Popen(args, cwd=self.src, stdout=out, stderr=subprocess.STDOUT,
                                       env=env, start_new_session=True)
            try:
                return process.wait(timeout=max(timeout, 1.0))
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
                return -signal.SIGKILL

    def configure(self, log: Path) -> None:
        if (self.build / "build.ninja").exists():
            return
        pybind11_dir = subprocess.run([str(VENV_PYTHON), "-m", "pybind11", "--cmakedir"],
                                      check=True, capture_output=True, text=True).stdout.strip()
        code = self.run([str(ROOT / ".venv" / "bin" / "cmake"), "-S", ".", "-B", str(self.build),
                         "-G", "Ninja", f"-DCMAKE_MAKE_PROGRAM={ROOT / '.venv' / 'bin' / 'ninja'}",
                         "-DHANDSCULPT_TESTS=ON", "-DHANDSCULPT_PYTHON=ON",
                         f"-DPython_EXECUTABLE={VENV_PYTHON}", f"-Dpybind11_DIR={pybind11_dir}"],
                        log, timeout=600)
        if code != 0:
            raise SystemExit(f"mutate: configuring the scratch build failed; see {log}")

    def build_core(self, log: Path, timeout: float) -> bool:
        """Builds the C++ tests and the module, and puts the module into the scratch package."""
        code = self.run([str(ROOT / ".venv" / "bin" / "ninja"), "-C", str(self.build)], log,
                        timeout)
        if code != 0:
            return False
        package = self.src / "python" / "handsculpt"
        for old in package.glob("_core*.so"):
            old.unlink()
        for module in self.build.glob("_core*.so"):
            shutil.copy2(module, package / module.name)
        self.dirty = False
        return True

    def env(self) -> dict:
        env = dict(os.environ, PYTHONPATH=str(self.src / "python"), PYTHONDONTWRITEBYTECODE="1")
        env.pop("PYTHONSTARTUP", None)
        return env

    def pytest(self, args: tuple[str, ...], log: Path, timeout: float) -> int:
        return self.run([str(VENV_PYTHON), "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                         *args], log, timeout, env=self.env())

    def ctest(self, regex: str, log: Path, timeout: float) -> int:
        args = [str(ROOT / ".venv" / "bin" / "ctest"), "--test-dir", str(self.build),
                "--output-on-failure", "--stop-on-failure", "--no-tests=error"]
        if regex:
            args += ["-R", regex]
        return self.run(args, log, timeout)


# --- one mutant ---------------------------------------------------------------------------------

def first_failure(log: Path) -> str:
    """The first failing test named in a log (pytest's FAILED/ERROR lines, ctest's lines)."""
    text = log.read_text(errors="replace")
    for pattern in (r"^(?:FAILED|ERROR) (\S+)", r"\d+ - (\S+) \(Failed\)", r"\[  FAILED  \] (\S+)"):
        match = re.search(pattern, text, re.MULTILINE)
        if match:
            return match.group(1)
    return "see " + str(log)


def run_mutant(scratch: Scratch, mutant: Mutant, timeout: float) -> Outcome:
    started = time.monotonic()
    log = scratch.log_dir / f"{mutant.id}.log"
    log.write_text(f"{mutant.id}: {mutant.file}\n--- old\n{mutant.old}\n+++ new\n{mutant.new}\n")
    target = scratch.src / mutant.file
    original = target.read_text() if target.is_file() else None
    count = original.count(mutant.old) if original is not None else 0
    if count != 1:
        where = "the file is missing" if original is None else f"found {count} times"
        return Outcome(mutant, "not-applied", 0.0, f"old text {where}")

    def left() -> float:
        return timeout - (time.monotonic() - started)

    stat = target.stat()
    target.write_text(original.replace(mutant.old, mutant.new))
    try:
        if mutant.cpp or scratch.dirty:
            scratch.dirty = True
            if not scratch.build_core(log, left()):
                status = "timeout" if left() <= 0 else "build-failed"
                return Outcome(mutant, status, time.monotonic() - started, "see " + str(log))
        if mutant.ctest is not None:
            code = scratch.ctest(mutant.ctest, log, left())
            if code != 0:
                return finish(mutant, code, started, log)
        for args in mutant.pytest:
            code = scratch.pytest(args, log, left())
            if code != 0:
                return finish(mutant, code, started, log)
        return Outcome(mutant, "survived", time.monotonic() - started)
    finally:
        target.write_text(original)
        if mutant.cpp:
            scratch.dirty = True        # the module was built from the mutant
        else:
            os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns))


# pytest's exit code when the selection matched no test: a wrong catalog entry, not a kill.
PYTEST_NO_TESTS = 5


def finish(mutant: Mutant, code: int, started: float, log: Path) -> Outcome:
    seconds = time.monotonic() - started
    if code == PYTEST_NO_TESTS:
        return Outcome(mutant, "no-tests", seconds, "a pytest selection matched no test")
    if code == -signal.SIGKILL:
        return Outcome(mutant, "timeout", seconds, "ran past the time limit: counted as killed")
    return Outcome(mutant, "killed", seconds, first_failure(log))


def baseline(scratch: Scratch, mutants: list[Mutant], timeout: float) -> None:
    """Every test command once, unmutated: each must pass, or the mutants' results mean nothing."""
    log = scratch.log_dir / "baseline.log"
    log.write_text("baseline\n")
    regexes = sorted({m.ctest for m in mutants if m.ctest is not None})
    commands = sorted({args for m in mutants for args in m.pytest})
    started = time.monotonic()
    for regex in regexes:
        if scratch.ctest(regex, log, timeout) != 0:
            raise SystemExit(f"mutate: ctest -R '{regex}' fails without any mutant; see {log}")
    for args in commands:
        if scratch.pytest(args, log, timeout) != 0:
            raise SystemExit(f"mutate: pytest {' '.join(args)} fails without any mutant; "
                             f"see {log}")
    print(f"baseline: {len(regexes)} ctest and {len(commands)} pytest commands pass "
          f"({time.monotonic() - started:.0f} s)", flush=True)


# --- the run ------------------------------------------------------------------------------------

def print_list(mutants: list[Mutant]) -> None:
    for m in mutants:
        tests = ([f"ctest -R '{m.ctest}'"] if m.ctest is not None else []) + \
            [shlex.join(t) for t in m.pytest]
        state = f"  [pending: {m.pending}]" if m.pending else ""
        print(f"{m.id}  {m.file}{state}\n    {m.why}\n    tests: {'; '.join(tests)}")


def print_table(outcomes: list[Outcome], total: float) -> None:
    width = max([len(o.mutant.id) for o in outcomes] + [6])
    print(f"\n{'mutant':<{width}}  {'status':<12} {'time':>7}  first failing test / detail")
    for o in outcomes:
        print(f"{o.mutant.id:<{width}}  {o.status:<12} {o.seconds:>6.0f}s  {o.detail}")
    counted = [o for o in outcomes if o.status in ("killed", "timeout", "survived")]
    killed = [o for o in counted if o.status != "survived"]
    print(f"\nscore: {len(killed)}/{len(counted)} killed"
          f"{f' ({100 * len(killed) / len(counted):.0f}%)' if counted else ''}; "
          f"total {total / 60:.1f} min")
    for o in outcomes:
        if o.status == "survived":
            m = o.mutant
            print(f"\nSURVIVOR {m.id} ({m.file}): {m.why}\n"
                  f"  - {m.old.strip()}\n  + {m.new.strip()}")
    broken = [o for o in outcomes if o.status not in ("killed", "timeout", "survived")]
    for o in broken:
        print(f"\nNOT RUN {o.mutant.id} ({o.mutant.file}): {o.status}, {o.detail}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/mutate", description=__doc__.split("\n")[0])
    parser.add_argument("ids", nargs="*", help="run only these mutants (pending ones included)")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--scratch", type=Path,
                        default=Path("/tmp") / f"handsculpt-mutate-{getpass.getuser()}",
                        help="scratch folder, kept between runs (default: %(default)s)")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S,
                        help="seconds per mutant before it counts as killed (default: %(default)s)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the unmutated run of the test commands")
    args = parser.parse_args(argv)

    mutants = load_catalog()
    if args.list:
        print_list(mutants)
        return 0
    if args.ids:
        by_id = {m.id: m for m in mutants}
        unknown = [i for i in args.ids if i not in by_id]
        if unknown:
            parser.error(f"unknown mutant ids: {', '.join(unknown)} (see --list)")
        chosen = [by_id[i] for i in args.ids]
    else:
        chosen = [m for m in mutants if not m.pending]
    if not VENV_PYTHON.exists():
        parser.error(f"{VENV_PYTHON} is missing: run scripts/setup first")
    scratch_root = args.scratch.resolve()
    if scratch_root == ROOT or ROOT in scratch_root.parents:
        parser.error("--scratch: must lie outside the source tree")

    # Started in the background (nohup, &), SIGINT is ignored and the children would inherit
    # that: the tests that stop an emulator with SIGINT need it caught here (children get the
    # default again at exec).
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    started = time.monotonic()
    log_dir = scratch_root / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    sync_scratch(scratch_root)
    scratch = Scratch(scratch_root, log_dir)
    build_log = log_dir / "build.log"
    build_log.write_text("build\n")
    scratch.configure(build_log)
    if not scratch.build_core(build_log, args.timeout):
        raise SystemExit(f"mutate: the unmutated scratch build fails; see {build_log}")
    print(f"scratch copy {scratch.src} built ({time.monotonic() - started:.0f} s); "
          f"{len(chosen)} mutants", flush=True)
    if not args.no_baseline:
        baseline(scratch, chosen, args.timeout)

    outcomes = []
    for k, mutant in enumerate(chosen, 1):
        outcome = run_mutant(scratch, mutant, args.timeout)
        outcomes.append(outcome)
        print(f"[{k}/{len(chosen)}] {mutant.id}: {outcome.status} ({outcome.seconds:.0f} s) "
              f"{outcome.detail}", flush=True)
    if scratch.dirty:                   # leave the scratch build matching the sources
        scratch.build_core(build_log, args.timeout)
    print_table(outcomes, time.monotonic() - started)
    return 0 if all(o.status in ("killed", "timeout") for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
