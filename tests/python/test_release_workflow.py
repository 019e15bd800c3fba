"""The release workflow (.github/workflows/release.yml), which cannot run here, read as data.

problems() says what is wrong with a parsed workflow, given pyproject.toml and the job table of
docs/platforms.md ("Release workflow"): every (platform, Python) that scripts/build_extension.py
makes zips for (PLATFORMS) is built by cibuildwheel, natively and with the tests of
tests/native-subset.txt, and nothing else is; the sdist is built and tested; publishing happens
only on v* tags and only after every build and its tests; every platform gets its zips from the
published wheels; the job names and runners are the table's. Each check is shown failing on a
mutated copy of the workflow, of pyproject.toml or of the table.
"""

from __future__ import annotations

import copy
import fnmatch
import re
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import build_extension  # noqa: E402
import extension_checks  # noqa: E402

WORKFLOW = ROOT / ".github" / "workflows" / "release.yml"
DOC = ROOT / "docs" / "platforms.md"
SUBSET = "tests/native-subset.txt"
ON_TAGS = "startsWith(github.ref, 'refs/tags/v')"
# What each hosted runner is: cibuildwheel's platform and the machine's own architecture.
RUNNERS = {
    "windows-latest": ("windows", "AMD64"),
    "macos-14": ("macos", "arm64"),
    "macos-15-intel": ("macos", "x86_64"),
    "ubuntu-latest": ("linux", "x86_64"),
}
# cibuildwheel's identifier suffix per (platform, arch), and the ones it must not build.
IDENTIFIER = {
    ("windows", "AMD64"): ["win_amd64"],
    ("macos", "arm64"): ["macosx_arm64"],
    ("macos", "x86_64"): ["macosx_x86_64"],
    ("linux", "x86_64"): ["manylinux_x86_64", "musllinux_x86_64"],
}
BLENDER_PLATFORM = {"win_amd64": "windows-x64", "macosx_arm64": "macos-arm64",
                    "macosx_x86_64": "macos-x64", "manylinux_x86_64": "linux-x64"}
# The CPythons cibuildwheel could build: more than Blender's, so that a selector too wide shows.
CANDIDATE_PYTHONS = ("3.10", "3.11", "3.12", "3.13", "3.14")


def load_workflow() -> dict:
    return yaml.safe_load(WORKFLOW.read_text(encoding="utf-8"))


def load_pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def doc_table(text: str) -> set[tuple[str, str]]:
    """The (job, runner) rows of the table in the "## Release workflow" section."""
    section = text.split("\n## Release workflow\n", 1)
    if len(section) != 2:
        return set()
    body = section[1].split("\n## ", 1)[0]
    return set(re.findall(r"^\| `([\w-]+)` \| `([\w.-]+)` \|", body, flags=re.M))


def expected_pairs() -> set[tuple[str, str]]:
    return {(platform, python) for platform, pythons in build_extension.PLATFORMS.items()
            for python in pythons}


def steps(job: dict) -> list[dict]:
    return job.get("steps") or []


def uses(job: dict, action: str) -> list[dict]:
    return [s for s in steps(job) if str(s.get("uses", "")).split("@")[0] == action]


def runs(job: dict) -> str:
    return "\n".join(str(s.get("run", "")) for s in steps(job))


def matrix(job: dict) -> list[dict]:
    return (job.get("strategy") or {}).get("matrix", {}).get("include") or [{}]


def runners(job: dict) -> list[str]:
    """The runners a job runs on: its runs-on, or each matrix entry's runner."""
    runs_on = str(job.get("runs-on", ""))
    if "matrix.runner" in runs_on:
        return [str(entry.get("runner")) for entry in matrix(job)]
    return [runs_on]


def needs(job: dict) -> list[str]:
    value = job.get("needs") or []
    return [value] if isinstance(value, str) else list(value)


def ancestors(jobs: dict, name: str) -> set[str]:
    """Every job `name` waits for, directly or through others."""
    seen: set[str] = set()
    todo = needs(jobs.get(name, {}))
    while todo:
        parent = todo.pop()
        if parent not in seen:
            seen.add(parent)
            todo.extend(needs(jobs.get(parent, {})))
    return seen


def words(value) -> list[str]:
    return value.split() if isinstance(value, str) else list(value or [])


def only_on_tags(job: dict) -> bool:
    return ON_TAGS in str(job.get("if", ""))


def cibuildwheel_problems(name: str, job: dict, cibw: dict) -> tuple[set, list[str]]:
    """The (platform, Python) pairs job `name` builds with cibuildwheel, and what is wrong."""
    problems = []
    (step,) = uses(job, "pypa/cibuildwheel")
    if "@v" not in str(step["uses"]):
        problems.append(f"{name}: cibuildwheel is not pinned to a release ({step['uses']})")
    env = {**(job.get("env") or {}), **(step.get("env") or {})}
    build = words(env.get("CIBW_BUILD", cibw.get("build", "*")))
    skip = words(env.get("CIBW_SKIP", cibw.get("skip", "")))
    if words(env.get("CIBW_TEST_SKIP", cibw.get("test-skip", ""))):
        problems.append(f"{name}: cibuildwheel skips tests (test-skip)")
    built = set()
    for runner in runners(job):
        if runner not in RUNNERS:
            problems.append(f"{name}: unknown runner {runner!r}")
            continue
        system, arch = RUNNERS[runner]
        archs = words(cibw.get(system, {}).get("archs", cibw.get("archs", "auto")))
        for wanted in archs:
            if wanted not in ("native", "auto", arch):
                problems.append(f"{name}: builds {wanted} on {runner} ({arch}): not tested "
                                "natively")
        for python in CANDIDATE_PYTHONS:
            for suffix in IDENTIFIER[(system, arch)]:
                identifier = f"cp{python.replace('.', '')}-{suffix}"
                if any(fnmatch.fnmatch(identifier, b) for b in build) and \
                        not any(fnmatch.fnmatch(identifier, s) for s in skip):
                    built.add((BLENDER_PLATFORM.get(suffix, suffix), python))
    return built, problems


def cibw_test_problems(cibw: dict) -> list[str]:
    """The tests cibuildwheel runs on each wheel: the bpy-free subset, from a copy of tests/."""
    problems = []
    command = str(cibw.get("test-command", ""))
    if "pytest" not in command or f"@{SUBSET}" not in command:
        problems.append(f"cibuildwheel's test-command does not run pytest @{SUBSET}")
    if "tests" not in words(cibw.get("test-sources")):
        problems.append("cibuildwheel's test-sources leave out tests/")
    if "pytest" not in " ".join(words(cibw.get("test-requires"))):
        problems.append("cibuildwheel's test-requires lack pytest")
    missing = [line for line in (ROOT / SUBSET).read_text().split() if not (ROOT / line).is_file()]
    if missing:
        problems.append(f"{SUBSET} names missing files: {missing}")
    return problems


def zip_problems(name: str, job: dict) -> list[str]:
    """The zip job: per platform, the published wheels of its Pythons, then build-extension."""
    problems = []
    text = runs(job)
    for flag in ("--no-deps", "--only-binary=:all:", "--python-version", "--platform"):
        if "pip download" not in text or flag not in text:
            problems.append(f"{name}: the wheels are not downloaded with pip download {flag}")
    if "--platform ${{ matrix.platform }}" not in text or "--wheels" not in text:
        problems.append(f"{name}: build-extension is not run with --platform ${{{{ matrix."
                        "platform }} and --wheels")
    covered = {}
    for entry in matrix(job):
        platform = entry.get("platform")
        covered[platform] = set(words(entry.get("pythons")))
        for tag in words(entry.get("wheel-platforms")):
            found = extension_checks.blender_platforms([f"handsculpt-0-cp311-cp311-{tag}.whl"])
            if found != [platform]:
                problems.append(f"{name}: wheel tag {tag} is for {found or 'no platform'}, "
                                f"not {platform}")
    for platform, pythons in build_extension.PLATFORMS.items():
        if platform not in covered:
            problems.append(f"{name}: no zips for {platform}")
        elif covered[platform] != set(pythons):
            problems.append(f"{name}: {platform}'s zips are for {sorted(covered[platform])}, "
                            f"not {sorted(pythons)}")
    return problems


def problems(workflow: dict, pyproject: dict, doc: str) -> list[str]:
    """Everything wrong with the release workflow; empty when it is sound."""
    found = []
    jobs = workflow.get("jobs") or {}
    cibw = pyproject.get("tool", {}).get("cibuildwheel", {})
    # PyYAML reads the key `on` as True (YAML 1.1).
    triggers = workflow.get("on", workflow.get(True)) or {}
    if "v*" not in words((triggers.get("push") or {}).get("tags")):
        found.append("the workflow does not run on pushed v* tags")

    wheel_jobs = [n for n, j in jobs.items() if uses(j, "pypa/cibuildwheel")]
    built: set = set()
    for name in wheel_jobs:
        pairs, issues = cibuildwheel_problems(name, jobs[name], cibw)
        built |= pairs
        found += issues
    wanted = expected_pairs()
    found += [f"{p} cp{py.replace('.', '')} is not built" for p, py in sorted(wanted - built)]
    found += [f"{p} cp{py.replace('.', '')} is built but no zip takes it"
              for p, py in sorted(built - wanted)]
    found += cibw_test_problems(cibw)

    sdist_jobs = [n for n, j in jobs.items() if "build --sdist" in runs(j)]
    if not sdist_jobs:
        found.append("no job builds the sdist")
    for name in sdist_jobs:
        if f"pytest @{SUBSET}" not in runs(jobs[name]) or "pip wheel" not in runs(jobs[name]):
            found.append(f"{name}: no wheel built and tested from the sdist")

    publish = [n for n, j in jobs.items() if uses(j, "pypa/gh-action-pypi-publish")]
    if len(publish) != 1:
        found.append(f"expected one job publishing to PyPI, found {publish}")
    for name in publish:
        job = jobs[name]
        if not only_on_tags(job):
            found.append(f"{name}: publishes on more than v* tags (if: {ON_TAGS})")
        for build in [*wheel_jobs, *sdist_jobs]:
            if build not in ancestors(jobs, name):
                found.append(f"{name}: does not wait for {build} and its tests")
        if (job.get("permissions") or {}).get("id-token") != "write":
            found.append(f"{name}: no id-token: write (trusted publishing)")
        environment = job.get("environment")
        if (environment.get("name") if isinstance(environment, dict) else environment) != "pypi":
            found.append(f"{name}: not in the environment pypi")

    zip_jobs = [n for n, j in jobs.items() if "scripts/build-extension" in runs(j)]
    if not zip_jobs:
        found.append("no job runs scripts/build-extension")
    release_jobs = [n for n, j in jobs.items() if "gh release" in runs(j)]
    if not release_jobs:
        found.append("no job attaches the zips to the GitHub release")
    for name in zip_jobs:
        found += zip_problems(name, jobs[name])
    for name in [*zip_jobs, *release_jobs]:
        if not only_on_tags(jobs[name]):
            found.append(f"{name}: runs on more than v* tags (if: {ON_TAGS})")
        if not set(publish) <= ancestors(jobs, name):
            found.append(f"{name}: does not run after publishing")
    for name in release_jobs:
        if not set(zip_jobs) <= ancestors(jobs, name):
            found.append(f"{name}: does not wait for the zips")

    rows = {(name, runner) for name, job in jobs.items() for runner in runners(job)}
    table = doc_table(doc)
    found += [f"docs/platforms.md lacks the job {n} on {r}" for n, r in sorted(rows - table)]
    found += [f"docs/platforms.md lists {n} on {r}, which the workflow lacks"
              for n, r in sorted(table - rows)]
    return found


def test_release_workflow_is_sound():
    assert problems(load_workflow(), load_pyproject(), DOC.read_text(encoding="utf-8")) == []


def test_the_pairs_come_from_build_extension():
    # The matrix the issue names, as scripts/build_extension.py has it.
    assert expected_pairs() == {("windows-x64", "3.11"), ("windows-x64", "3.13"),
                                ("macos-arm64", "3.11"), ("macos-arm64", "3.13"),
                                ("macos-x64", "3.11"), ("linux-x64", "3.11"),
                                ("linux-x64", "3.13")}


def job(workflow: dict, name: str) -> dict:
    return workflow["jobs"][name]


def entries(workflow: dict, name: str) -> list:
    return job(workflow, name)["strategy"]["matrix"]["include"]


def drop_entry(name: str, platform: str):
    def mutate(w, p, d):
        entries(w, name)[:] = [e for e in entries(w, name) if e["platform"] != platform]
    return mutate


def set_step_env(name: str, action: str, **env):
    def mutate(w, p, d):
        uses(job(w, name), action)[0]["env"] = env
    return mutate


def set_cibw(key: str, value, table: str | None = None):
    def mutate(w, p, d):
        cibw = p["tool"]["cibuildwheel"]
        (cibw[table] if table else cibw)[key] = value
    return mutate


def set_job(name: str, key: str, value):
    def mutate(w, p, d):
        if value is None:
            job(w, name).pop(key, None)
        else:
            job(w, name)[key] = value
    return mutate


def rename_job(old: str, new: str):
    def mutate(w, p, d):
        w["jobs"] = {new if k == old else k: v for k, v in w["jobs"].items()}
    return mutate


def set_entry(name: str, platform: str, key: str, value):
    def mutate(w, p, d):
        for entry in entries(w, name):
            if entry["platform"] == platform:
                entry[key] = value
    return mutate


def edit_run(name: str, old: str, new: str):
    def mutate(w, p, d):
        for step in steps(job(w, name)):
            if "run" in step:
                step["run"] = step["run"].replace(old, new)
    return mutate


def no_tag_trigger(w, p, d):
    w[True]["push"] = {"branches": ["main"]}


def drop_doc_row(row: str):
    def mutate(w, p, d):
        d[0] = "\n".join(line for line in d[0].splitlines() if not line.startswith(row))
    return mutate


MUTATIONS = {
    "an Intel Mac runner dropped": (drop_entry("wheels", "macos-x64"),
                                    "macos-x64 cp311 is not built"),
    "cp313 skipped in the step's env": (set_step_env("wheels", "pypa/cibuildwheel",
                                                     CIBW_SKIP="cp313-*"),
                                        "windows-x64 cp313 is not built"),
    "cp313 for Intel Macs not skipped": (set_cibw("skip", ["*-musllinux_*"]),
                                         "macos-x64 cp313 is built but no zip takes it"),
    "musllinux not skipped": (set_cibw("skip", ["cp313-macosx_x86_64"]),
                              "musllinux_x86_64 cp311 is built"),
    "cp312 selected": (set_cibw("build", ["cp311-*", "cp312-*", "cp313-*"]),
                       "linux-x64 cp312 is built but no zip takes it"),
    "both Mac arches on each Mac": (set_cibw("archs", ["x86_64", "arm64"], "macos"),
                                    "builds x86_64 on macos-14 (arm64): not tested natively"),
    "an unknown runner": (set_entry("wheels", "linux-x64", "runner", "ubuntu-24.04-arm"),
                          "unknown runner 'ubuntu-24.04-arm'"),
    "cibuildwheel unpinned": (lambda w, p, d: uses(job(w, "wheels"), "pypa/cibuildwheel")[0]
                              .update(uses="pypa/cibuildwheel@main"), "not pinned"),
    "tests skipped": (set_cibw("test-skip", "*"), "skips tests"),
    "another test command": (set_cibw("test-command", "python -c 'import handsculpt'"),
                             "does not run pytest @tests/native-subset.txt"),
    "tests/ not copied": (set_cibw("test-sources", ["pyproject.toml"]),
                          "test-sources leave out tests/"),
    "the sdist's wheel untested": (edit_run("sdist", "python -m pytest @tests/native-subset.txt",
                                            "true"), "sdist: no wheel built and tested"),
    "no sdist": (edit_run("sdist", "build --sdist", "build --wheel"), "no job builds the sdist"),
    "publish on every push": (set_job("publish", "if", None),
                              "publish: publishes on more than v* tags"),
    "publish not waiting for the sdist": (set_job("publish", "needs", ["wheels"]),
                                          "publish: does not wait for sdist"),
    "no tag trigger": (no_tag_trigger, "does not run on pushed v* tags"),
    "no id-token": (set_job("publish", "permissions", {"contents": "read"}), "no id-token"),
    "another environment": (set_job("publish", "environment", "release"),
                            "not in the environment pypi"),
    "no zips for Linux": (drop_entry("zips", "linux-x64"), "zips: no zips for linux-x64"),
    "Windows zips for one Python": (set_entry("zips", "windows-x64", "pythons", "3.11"),
                                    "windows-x64's zips are for ['3.11']"),
    "a wrong wheel tag": (set_entry("zips", "windows-x64", "wheel-platforms", "win32"),
                          "wheel tag win32 is for no platform"),
    "zips before publishing": (set_job("zips", "needs", None),
                               "zips: does not run after publishing"),
    "zips on every push": (set_job("zips", "if", None), "zips: runs on more than v* tags"),
    "zips from built wheels": (edit_run("zips", "--only-binary=:all:", ""),
                               "not downloaded with pip download --only-binary=:all:"),
    "build-extension for every platform": (edit_run("zips", "--platform ${{ matrix.platform }}",
                                                    ""), "build-extension is not run with"),
    "release before the zips": (set_job("release", "needs", ["publish"]),
                                "release: does not wait for the zips"),
    "a job renamed": (rename_job("sdist", "source"),
                      "docs/platforms.md lacks the job source on ubuntu-latest"),
    "a row missing": (drop_doc_row("| `wheels` | `macos-15-intel` |"),
                      "docs/platforms.md lacks the job wheels on macos-15-intel"),
    "a runner changed": (set_entry("wheels", "macos-arm64", "runner", "macos-15-intel"),
                         "docs/platforms.md lists wheels on macos-14, which the workflow lacks"),
}


@pytest.mark.parametrize("mutation", list(MUTATIONS))
def test_each_check_fails_on_a_mutated_copy(mutation):
    mutate, expected = MUTATIONS[mutation]
    workflow, pyproject = copy.deepcopy(load_workflow()), copy.deepcopy(load_pyproject())
    doc = [DOC.read_text(encoding="utf-8")]
    mutate(workflow, pyproject, doc)
    found = problems(workflow, pyproject, doc[0])
    assert any(expected in problem for problem in found), found
