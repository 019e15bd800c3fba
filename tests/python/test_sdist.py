"""The sdist (`python -m build --sdist`) holds what a build from it needs, and nothing built.

The release workflow's sdist job builds a wheel from the sdist alone and runs the tests of
tests/native-subset.txt from the sdist's copy, so the sdist must carry: the CMake project and
every source and CMake file it names, the pyproject's toolchain file, the Python package, the
licence, and those tests. It must not carry build output, nor the hand model beyond what
pyproject.toml's sdist.include names. Built here without isolation (a few seconds); never compiled.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tarfile
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SUBSET = "tests/native-subset.txt"
REQUIRED = ("CMakeLists.txt", "pyproject.toml", "LICENSE", "README.md",
            "python/handsculpt/__init__.py", SUBSET, "tests/python/conftest.py")
# Never in an sdist: build output and environments.
BUILT = re.compile(r"^(build|dist|out|\.venv[^/]*)/|(^|/)__pycache__/|\.(so|pyd|whl|o)$")
MODEL = re.compile(r"\.task(\.NOTICE)?$")


def needed_files() -> list[str]:
    """What a build and the sdist job's tests read: REQUIRED, the sources and CMake files
    CMakeLists.txt names, the toolchain files pyproject.toml names, the tests in SUBSET."""
    cmake = (ROOT / "CMakeLists.txt").read_text(encoding="utf-8")
    named = re.findall(r"(?<![\w/])((?:cpp|cmake|tests)/[\w/.-]+\.(?:cpp|hpp|h|cmake))\b", cmake)
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    toolchains = re.findall(r'CMAKE_TOOLCHAIN_FILE\s*=\s*"([^"]+)"', pyproject)
    tests = (ROOT / SUBSET).read_text(encoding="utf-8").split()
    return sorted({*REQUIRED, *named, *toolchains, *tests})


def sdist_problems(names: list[str], pyproject: dict) -> list[str]:
    """What is wrong with an sdist whose members (less the top folder) are `names`."""
    have = set(names)
    found = [f"lacks {path}" for path in needed_files() if path not in have]
    for folder in ("cmake/", "cpp/src/", "cpp/include/", "python/handsculpt/"):
        if not any(name.startswith(folder) for name in names):
            found.append(f"lacks {folder}")
    found += [f"holds build output {name}" for name in names if BUILT.search(name)]
    allowed = set(pyproject["tool"]["scikit-build"].get("sdist", {}).get("include", []))
    found += [f"holds {name}, which sdist.include does not name" for name in names
              if MODEL.search(name) and name not in allowed]
    return found


@pytest.fixture(scope="module")
def sdist_names(tmp_path_factory) -> list[str]:
    out = tmp_path_factory.mktemp("sdist")
    done = subprocess.run([sys.executable, "-m", "build", "--sdist", "--no-isolation",
                           "--outdir", str(out), str(ROOT)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    (sdist,) = out.glob("handsculpt-*.tar.gz")
    with tarfile.open(sdist) as tar:
        members = [m.name for m in tar.getmembers() if m.isfile()]
    top = {name.split("/", 1)[0] for name in members}
    assert top == {sdist.name.removesuffix(".tar.gz")}, top
    return [name.split("/", 1)[1] for name in members]


def load_pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_sdist_holds_what_a_build_needs(sdist_names):
    assert sdist_problems(sdist_names, load_pyproject()) == []


def test_needed_files_include_the_sources_and_the_glm_fallback():
    needed = needed_files()
    assert "cpp/src/kernels/dispatch.cpp" in needed
    assert "cmake/glm.cmake" in needed
    assert "cmake/zig-toolchain.cmake" in needed


@pytest.mark.parametrize("mutation, expected", [
    (lambda n: [x for x in n if x != "LICENSE"], "lacks LICENSE"),
    (lambda n: [x for x in n if x != "cmake/glm.cmake"], "lacks cmake/glm.cmake"),
    (lambda n: [x for x in n if not x.startswith("cpp/")], "lacks cpp/src/"),
    (lambda n: [x for x in n if x != "tests/python/test_deform.py"],
     "lacks tests/python/test_deform.py"),
    (lambda n: [*n, "build/cp311/CMakeCache.txt"], "holds build output build/cp311"),
    (lambda n: [*n, "dist/handsculpt-0.1.0-cp311-cp311-linux_x86_64.whl"], "holds build output"),
    (lambda n: [*n, "python/handsculpt/_core.cpython-311-x86_64-linux-gnu.so"],
     "holds build output"),
    (lambda n: [*n, "build/hand-model/hand_landmarker.task"], "which sdist.include does not"),
])
def test_each_check_fails_on_a_doctored_sdist(sdist_names, mutation, expected):
    found = sdist_problems(mutation(list(sdist_names)), load_pyproject())
    assert any(expected in problem for problem in found), found
